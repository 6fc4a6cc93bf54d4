"""Pure pieces of the gateway: settings, robot list, validation, auth, rate limit, JSON conversion."""

from __future__ import annotations

import math
import re
from typing import Any

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from cerebra.common.settings import load_settings
from cerebra.gateway.convert import MAX_DEBUG_BYTES, brain_debug_to_dict, observation_to_dict, status_to_dict
from cerebra.gateway.models import BIDI_CONTROLS, TEXT_PATTERN, InstructionIn
from cerebra.gateway.security import RateLimiter, token_matches
from cerebra.gateway.server import proxy_options
from cerebra.gateway.settings import GatewaySettings, RobotSpec, parse_robots
from cerebra.v1 import cerebellum_pb2, sim_pb2


def test_robots_setting_parses_fleet_and_optional_sim() -> None:
    robots = parse_robots("r0=cerebellum-0:50052|sim-0:50051, r1=10.0.0.7:50052")
    assert robots == [RobotSpec("r0", "cerebellum-0:50052", "sim-0:50051"), RobotSpec("r1", "10.0.0.7:50052", "")]


@pytest.mark.parametrize("spec, words", [
    ("r0", "expected ID=CEREBELLUM"),
    ("r0=cerebellum", "not HOST:PORT"),
    ("r0=a:1|sim", "sim address"),
    ("r0=a:1,r0=b:2", "appears twice"),
    ("bad id=a:1", "expected ID="),
])
def test_bad_robots_setting_is_refused_with_the_entry_named(spec: str, words: str,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        load_settings(GatewaySettings, ["--robots", spec])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "GATEWAY_ROBOTS" in err and words in err


def test_trusted_proxies_setting_takes_addresses_and_networks(capsys: pytest.CaptureFixture[str]) -> None:
    assert proxy_options(load_settings(GatewaySettings, [])) == {"proxy_headers": False}
    s = load_settings(GatewaySettings, ["--trusted-proxies", " 10.0.0.5, 10.1.0.0/16,::1 "])
    assert proxy_options(s) == {"proxy_headers": True, "forwarded_allow_ips": "10.0.0.5,10.1.0.0/16,::1"}
    with pytest.raises(SystemExit) as exc:
        load_settings(GatewaySettings, ["--trusted-proxies", "proxy.local"])
    assert exc.value.code == 2 and "GATEWAY_TRUSTED_PROXIES" in capsys.readouterr().err


def test_single_robot_defaults_and_default_robot_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    s = load_settings(GatewaySettings, [])
    assert s.port == 8080 and s.robot_list() == [RobotSpec("default", "127.0.0.1:50052", "127.0.0.1:50051")]
    monkeypatch.setenv("GATEWAY_ROBOTS", "a=h:1,b=h:2")
    monkeypatch.setenv("GATEWAY_DEFAULT_ROBOT", "b")
    s = load_settings(GatewaySettings, [])
    assert [r.id for r in s.robot_list()] == ["a", "b"] and s.default_robot_id() == "b"


def test_unknown_default_robot_is_refused(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("GATEWAY_ROBOTS", "a=h:1")
    with pytest.raises(SystemExit):
        load_settings(GatewaySettings, ["--default-robot", "zz"])
    assert "GATEWAY_DEFAULT_ROBOT" in capsys.readouterr().err


def test_instruction_text_is_trimmed_and_checked() -> None:
    assert InstructionIn(text="  go to the white cylinder \t").text == "go to the white cylinder"
    assert InstructionIn(text="x" * 500).text == "x" * 500
    for bad, words in [("", "empty"), ("   ", "empty"), ("x" * 501, "501 characters"),
                       ("go\nthere", "control character (U+000A)"), ("a\x00b", "U+0000")]:
        with pytest.raises(ValidationError) as exc:
            InstructionIn(text=bad)
        assert words in str(exc.value)
    with pytest.raises(ValidationError):
        InstructionIn(text=5)  # type: ignore[arg-type]


@pytest.mark.parametrize("text, words", [
    ("go \ud800 there", "unpaired surrogate (not encodable as UTF-8) (U+D800)"),
    ("go\u2028there", "line separator (U+2028)"),
    ("go\u2029there", "paragraph separator"),
    ("go \u202eereht", "bidirectional-text control (U+202E)"),
    ("go \u2066x\u2069", "bidirectional-text control (U+2066)"),
    ("go\u200fx", "U+200F"),
    ("go\u061cx", "U+061C"),
    ("go\x85x", "control character (U+0085)"),
])
def test_instruction_text_refuses_unencodable_and_bidi_characters(text: str, words: str) -> None:
    with pytest.raises(ValidationError) as exc:
        InstructionIn(text=text)
    assert words in str(exc.value)


_TRICKY = sorted(BIDI_CONTROLS) + ["\ud800", "\udfff", "\u2028", "\u2029", " ", "\n", "\t", "\xa0", "\x00", "\ufeff",
                                  "\u3000", "\x85", "\x1f"]


@settings(derandomize=True, max_examples=400, deadline=None)
@given(st.text(st.one_of(st.characters(), st.sampled_from(_TRICKY)), max_size=40))
@example(" " * 3 + "x" * 500 + "\n")
@example("x" * 501)
@example("x" * 499 + "\u202e")
@example("\u2028go")
def test_text_pattern_in_the_schema_accepts_exactly_what_the_gateway_accepts(text: str) -> None:
    try:
        InstructionIn(text=text)
        accepted = True
    except ValidationError:
        accepted = False
    has_surrogate = any("\ud800" <= c <= "\udfff" for c in text.strip())  # not expressible in the pattern
    assert (re.search(TEXT_PATTERN, text) is not None and not has_surrogate) == accepted, ascii(text)


def test_token_compare() -> None:
    assert token_matches("s3cret", "Bearer s3cret")
    assert token_matches("s3cret", "bearer   s3cret ")
    assert not token_matches("s3cret", "Bearer s3cre")
    assert not token_matches("s3cret", "Basic s3cret")
    assert not token_matches("s3cret", None)
    assert token_matches("s3cret", None, query_token="s3cret")


def test_rate_limiter_allows_burst_then_refills() -> None:
    rl = RateLimiter(per_min=60, burst=3)
    assert [rl.acquire("a", now=0.0) for _ in range(3)] == [0.0, 0.0, 0.0]
    wait = rl.acquire("a", now=0.0)
    assert wait == pytest.approx(1.0)
    assert rl.acquire("b", now=0.0) == 0.0  # per client
    assert rl.acquire("a", now=1.01) == 0.0  # one token back after a second
    assert RateLimiter(per_min=0, burst=1).acquire("a") == 0.0  # off


def test_status_and_scan_json_have_no_infinities() -> None:
    st = cerebellum_pb2.Status(source=cerebellum_pb2.HARD_AVOID, brain_action_age_s=-1, observation_age_s=-1,
                               lidar=cerebellum_pb2.LidarMinima(front_min_m=0.3, left_min_m=math.inf,
                                                                obstacle_front=True))
    st.brain_outcomes.update({"ok": 7, "timeout": 2, "http_502": 1})
    d = status_to_dict("r0", st)
    assert d["lidar"]["right_min_m"] is None and d["lidar"]["global_min_m"] is None   # unset: no reading
    assert d["brain_outcomes"] == {"http_502": 1, "ok": 7, "timeout": 2}
    assert d["source"] == "hard_avoid" and d["instruction"] is None
    assert d["lidar"]["left_min_m"] is None and d["lidar"]["front_min_m"] == 0.3
    assert d["brain_action_age_s"] is None and d["observation_age_s"] is None and d["brain_latency_ms"] is None
    obs = sim_pb2.Observation(scan=sim_pb2.LaserScan(ranges=[1.0, math.inf, 0.12], range_max=3.5))
    assert observation_to_dict("r0", obs)["scan"]["ranges"] == [1.0, None, 0.12]


def test_brain_debug_passes_objects_within_the_cap_and_nothing_else() -> None:
    def out(text: str) -> dict[str, Any]:
        return brain_debug_to_dict("r0", cerebellum_pb2.BrainDebug(json=text, episode_id="ep-1", sim_time=3.25))

    assert out('{"path": [[0, 0], [1, 2]], "mode": "explore"}') == {
        "debug": {"path": [[0, 0], [1, 2]], "mode": "explore"}, "episode_id": "ep-1", "sim_time": 3.25, "robot": "r0"}
    assert out("") == {"debug": None, "episode_id": "ep-1", "sim_time": 3.25, "robot": "r0"}  # none yet
    filler = '{"map": {"png_b64": "%s"}}'
    at_cap = filler % ("A" * (MAX_DEBUG_BYTES - len(filler % "")))
    assert len(at_cap) == MAX_DEBUG_BYTES and out(at_cap)["debug"] is not None
    for bad in (filler % ("A" * MAX_DEBUG_BYTES),  # over the 64 kB cap
                '{"pose": [NaN, 0, 0]}', '{"pose": [Infinity, 0, 0]}',  # not JSON: would break the response
                "[1, 2]", '"text"', "{not json"):
        assert out(bad)["debug"] is None, bad


def test_a_time_limit_must_be_a_number_not_a_bool_or_a_string() -> None:
    import pydantic

    from cerebra.gateway.models import InstructionIn

    assert InstructionIn(text="go", time_limit_s=5).time_limit_s == 5.0
    for bad in (False, True, "5"):
        with pytest.raises(pydantic.ValidationError, match="time_limit_s"):
            InstructionIn(text="go", time_limit_s=bad)
