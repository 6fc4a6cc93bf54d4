"""The shared helpers behave as services rely on: settings errors name the setting, health flips."""

import grpc
import pytest
from pydantic_settings import BaseSettings, SettingsConfigDict

from cerebra.common.grpc_util import add_health_and_reflection, check_health, set_serving
from cerebra.common.metrics import MetricsServer
from cerebra.common.settings import load_settings


class DemoSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="DEMO_")
    grpc_port: int = 50051
    clock: str = "realtime"


def test_flags_override_env(monkeypatch):
    monkeypatch.setenv("DEMO_CLOCK", "lockstep")
    monkeypatch.setenv("DEMO_GRPC_PORT", "1")
    s = load_settings(DemoSettings, ["--grpc-port", "123"])
    assert (s.grpc_port, s.clock) == (123, "lockstep")


def test_bad_setting_names_flag_and_env(capsys):
    with pytest.raises(SystemExit) as exc:
        load_settings(DemoSettings, ["--grpc-port", "abc"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--grpc-port" in err and "DEMO_GRPC_PORT" in err and "'abc'" in err


def test_health_not_serving_until_set():
    from concurrent import futures

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
    health = add_health_and_reflection(server, ["demo.Service"])
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        with grpc.insecure_channel(f"127.0.0.1:{port}") as ch:
            assert not check_health(ch, "demo.Service")
            set_serving(health, ["demo.Service"])
            assert check_health(ch, "demo.Service")
    finally:
        server.stop(0)


def test_metrics_server_serves_metrics_and_readiness():
    import urllib.error
    import urllib.request

    ready = {"v": False}
    srv = MetricsServer("127.0.0.1", 0, ready=lambda: ready["v"]).start()
    try:
        base = f"http://127.0.0.1:{srv.port}"
        assert b"python_info" in urllib.request.urlopen(base + "/metrics").read()
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(base + "/readyz")
        assert e.value.code == 503
        ready["v"] = True
        assert urllib.request.urlopen(base + "/readyz").status == 200
    finally:
        srv.stop()


def test_alias_choices_error_names_the_spec_env(capsys):
    from pydantic import AliasChoices, Field

    class AliasSettings(BaseSettings):
        model_config = SettingsConfigDict(env_prefix="DEMO_", populate_by_name=True)
        max_lin: float = Field(5.5, gt=0, validation_alias=AliasChoices("max_lin", "VLA_MAX_LIN"))

    with pytest.raises(SystemExit):
        load_settings(AliasSettings, ["--max-lin", "-1"])
    assert "env VLA_MAX_LIN" in capsys.readouterr().err
