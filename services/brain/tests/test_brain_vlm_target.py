"""The field report, as a test: the `cloud` backend with default settings against a llama.cpp-like
server that refuses response_format json_schema with HTTP 500 (before: every /act answered 502).

The stand-in answers like a random tiny model (seeded): sometimes a valid action, sometimes garbage
(huge integers, 1e999, NaN, hex, prose, truncated JSON). No refusal may reach a caller, at least
40 % of the answers are 200 with finite clamped actions, every other one an honest 502 counted as
a parse failure.
"""

from __future__ import annotations

import math
import re

from standins.openai import OpenAIStandIn, random_tiny_model

REQUESTS = 60
MAX_LIN, MAX_ANG = 5.5, 2.5   # the brain range (VLA_MAX_LIN / VLA_MAX_ANG defaults)


def test_default_settings_against_a_server_that_refuses_json_schema_with_500(brain_factory):
    srv = OpenAIStandIn("llamacpp", reply=random_tiny_model(seed=7, valid_share=0.5))
    try:
        brain = brain_factory("--backend", "cloud", "--cloud-base-url", srv.url + "/v1", "--cloud-model", "tiny")
        answers = [brain.act() for _ in range(REQUESTS)]
        metrics = brain.client.get("/metrics").text
    finally:
        srv.close()
    ok = [r.json()["action"] for r in answers if r.status_code == 200]
    print(f"{len(ok)}/{REQUESTS} answered 200")
    failed = [r.json()["detail"] for r in answers if r.status_code != 200]
    assert {r.status_code for r in answers} <= {200, 502}
    assert not [d for d in failed if "HTTP" in d]                   # no refusal or upstream error reached a caller
    assert len(ok) >= 0.4 * REQUESTS, f"{len(ok)}/{REQUESTS} answered 200"
    for a in ok:
        assert math.isfinite(a["linear_x"]) and math.isfinite(a["angular_z"])
        assert abs(a["linear_x"]) <= MAX_LIN and abs(a["angular_z"]) <= MAX_ANG
    counted = re.search(r'cerebra_brain_parse_failures_total\{backend="cloud"\} (\S+)', metrics)
    assert counted is not None and float(counted.group(1)) == len(failed)
    sent = [p.body.get("response_format") for p in srv.posts() if "camera image" in p.body["messages"][0]["content"]]
    assert len(sent) == REQUESTS and all(rf == {"type": "json_object", "schema": sent[0]["schema"]} for rf in sent)
