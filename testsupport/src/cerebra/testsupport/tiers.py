"""Test tiers by what a test starts, set once per file or directory (see TIERS), and the guard that keeps
the unit tier honest.

- `unit`: starts nothing. Pure code, in-process MuJoCo, in-thread gRPC/HTTP servers. `make test-fast`.
- `process`: starts service processes or other programs (cerebra-*, prometheus, kubectl, chromium).
- `robosuite`: builds a robosuite Panda env (in process or in a started sim).
- `torch_model`: trains, saves or loads a torch policy (ACT, SmolVLA, the tiny models).
- `compose`: needs a Docker engine (`make test-compose`).

A file gets the markers of the longest TIERS entry that is a prefix of its path; a file no entry covers runs
as `process` (the terminal summary names it, so it gets a line). A test marked `unit` that starts a
process fails, naming the program: move its file to the tier it belongs to.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

TIER_MARKERS = ("unit", "process", "robosuite", "torch_model", "compose")  # registered in pyproject.toml

U, P, R, T = ("unit",), ("process",), ("robosuite",), ("torch_model",)

# Path (a directory, a file, or a file::test for the process tests of a mostly pure file), from the repository
# root -> markers. The longest matching entry wins. A new test file needs a line here.
TIERS: dict[str, tuple[str, ...]] = {
    "tests/compose": P,   # the stack suite: `cerebra up` + Prometheus here, containers with --compose
    "tests/compose/test_compose_containers.py": ("compose",),
    "tests/compose/test_arm_stack.py": ("compose",),
    "tests/repo": U,
    "tests/testsupport": U,
    "tests/testsupport/test_testsupport_interrupt.py": P,
    "tests/testsupport/test_testsupport_launcher.py": P,
    # cli
    "cli/tests/test_arm_expert.py": U,
    "cli/tests/test_cli_gateway.py": P,
    "cli/tests/test_cli_help.py": U,
    "cli/tests/test_cli_help.py::test_help_exits_0_without_a_traceback": P,
    "cli/tests/test_cli_status_format.py": U,
    "cli/tests/test_cli_taskwait.py": U,
    "cli/tests/test_cli_up_lifecycle.py": P,
    "cli/tests/test_cli_up_supervise.py": U,
    "cli/tests/test_cli_up_supervise.py::test_a_crash_looping_child_is_restarted_with_backoff_then_given_up": P,
    "cli/tests/test_cli_up_supervise.py::test_a_restarted_child_keeps_running": P,
    "cli/tests/test_cli_up_supervise.py::test_a_sigstopped_child_is_restarted_once_its_probe_failed_long_enough": P,
    "cli/tests/test_cli_up_supervise.py::test_no_restart_stops_at_the_first_death": P,
    "cli/tests/test_curve.py": U,
    "cli/tests/test_curve.py::test_a_summary_without_json_is_a_clear_error": P,
    "cli/tests/test_eval_arm_closed_loop.py": P + R,
    "cli/tests/test_eval_arm_metrics.py": U,
    "cli/tests/test_eval_arm_stackclient.py": P,
    "cli/tests/test_eval_arm_usage.py": P + R,
    "cli/tests/test_eval_bench_e2e.py": P,
    "cli/tests/test_eval_brain_failures.py": U,
    "cli/tests/test_eval_brain_failures.py::test_eval_with_a_brain_that_always_answers_502": P,
    "cli/tests/test_eval_brain_unusable.py": U,
    "cli/tests/test_eval_brain_unusable.py::test_eval_with_an_unreachable_cloud_upstream_stops_within_seconds_naming_it":
        P,
    "cli/tests/test_eval_closed_loop.py": P,
    "cli/tests/test_eval_metrics.py": U,
    "cli/tests/test_eval_plot_map.py": U,
    "cli/tests/test_eval_plot_map.py::test_eval_keeps_the_brains_debug_object_of_each_episode_for_the_plot": P,
    "cli/tests/test_eval_streams.py": P,
    "cli/tests/test_eval_workers.py": U,
    "cli/tests/test_eval_workers.py::test_no_workers_or_several_on_one_running_stack_is_refused": P,
    "cli/tests/test_eval_workers.py::test_two_workers_give_the_rows_of_one": P,
    "cli/tests/test_planning_astar.py": U,
    "cli/tests/test_record_arm.py": P + R,
    "cli/tests/test_record_dataset.py": P,
    "cli/tests/test_record_expert.py": U,
    "cli/tests/test_record_features.py": U,
    "cli/tests/test_record_kill.py": U,
    "cli/tests/test_record_kill.py::test_kill_9_at_five_points_loses_no_finished_episode": P,
    "cli/tests/test_record_stack.py": P,
    "cli/tests/test_up_arm.py": U,
    "cli/tests/test_up_arm.py::test_a_mobile_only_brain_with_an_arm_scenario_exits_2_before_starting": P + R,
    "cli/tests/test_up_arm.py::test_help_lists_the_arm_scenarios": P + R,
    "cli/tests/test_up_arm.py::test_up_lift_serves_the_arm_through_the_gateway": P + R,
    "cli/tests/test_up_arm.py::test_up_lift_stops_cleanly_on_sigterm": P + R,
    # services/brain
    "services/brain/tests/test_brain_adversarial.py": P,
    "services/brain/tests/test_brain_app.py": U,
    "services/brain/tests/test_brain_arm.py": P + T + R,
    "services/brain/tests/test_brain_arm.py::test_checkpoint_features_that_do_not_fit_the_robot_fail_at_start_up": U,
    "services/brain/tests/test_brain_action_fit.py": U,
    "services/brain/tests/test_brain_arm_attacks.py": U,
    "services/brain/tests/test_brain_disconnect.py": P,
    "services/brain/tests/test_brain_http.py": P,
    "services/brain/tests/test_brain_lerobot.py": P + T,
    "services/brain/tests/test_brain_lerobot_state.py": U,
    "services/brain/tests/test_brain_local_model.py": P + T,
    "services/brain/tests/test_brain_nav.py": U,
    "services/brain/tests/test_brain_nav_closed_loop.py": P,
    "services/brain/tests/test_brain_nav_http.py": P,
    "services/brain/tests/test_brain_rule.py": U,
    "services/brain/tests/test_brain_rule_sim.py": U,
    "services/brain/tests/test_brain_schemathesis.py": P,
    "services/brain/tests/test_brain_settings.py": U,
    "services/brain/tests/test_brain_settings.py::test_bad_backend_settings_fail_at_start_up": P,
    "services/brain/tests/test_brain_settings.py::test_cloud_key_is_not_printed_on_bad_settings": P,
    "services/brain/tests/test_brain_settings.py::test_unknown_backend_exits_2_naming_the_setting": P,
    "services/brain/tests/test_brain_upstream_health.py": U,
    "services/brain/tests/test_brain_upstream_health.py::test_an_upstream_that_refuses_every_generation_is_not_ready":
        P,
    "services/brain/tests/test_brain_upstreams.py": P,
    "services/brain/tests/test_brain_vlm_formats.py": P,
    "services/brain/tests/test_brain_vlm_images.py": P,
    "services/brain/tests/test_brain_vlm_liveness.py": P,
    "services/brain/tests/test_brain_vlm_llamacpp.py": P,
    "services/brain/tests/test_brain_vlm_map.py": P,
    "services/brain/tests/test_brain_vlm_map_local.py": U,
    "services/brain/tests/test_brain_vlm_parser.py": U,
    "services/brain/tests/test_brain_vlm_target.py": P,
    "services/brain/tests/test_brain_workers.py": U,
    "services/brain/tests/test_brain_workers.py::test_model_backends_refuse_several_workers": P,
    # services/cerebellum
    "services/cerebellum/tests/test_cerebellum_arm.py": U,
    "services/cerebellum/tests/test_cerebellum_overruns.py": P + R,
    "services/cerebellum/tests/test_cerebellum_arm.py::test_a_cerebellum_started_before_the_arm_sim_waits_for_its_spec":
        P + R,
    "services/cerebellum/tests/test_cerebellum_arm.py::test_an_adversarial_brain_never_takes_the_arm_out_of_the_workspace_or_onto_the_table":
        P + R,
    "services/cerebellum/tests/test_cerebellum_arm.py::test_bad_brain_answers_never_reach_the_arm_which_holds": P + R,
    "services/cerebellum/tests/test_cerebellum_arm.py::test_the_cerebellum_asks_the_sim_and_drives_the_arm_at_its_rate":
        P + R,
    "services/cerebellum/tests/test_cerebellum_arm.py::test_the_real_adversarial_brain_through_the_cerebellum_makes_no_violation":
        P + R,
    "services/cerebellum/tests/test_cerebellum_arm.py::test_the_scripted_expert_still_lifts_the_cube_through_the_safety_layer":
        P + R,
    "services/cerebellum/tests/test_cerebellum_armparts.py": U,
    "services/cerebellum/tests/test_cerebellum_armsafety.py": U,
    "services/cerebellum/tests/test_cerebellum_brain_debug.py": U,
    "services/cerebellum/tests/test_cerebellum_brain_debug.py::test_a_debug_beyond_64_kb_is_not_kept_but_the_action_is_used":
        P,
    "services/cerebellum/tests/test_cerebellum_brain_debug.py::test_brain_sees_scan_and_pose_and_get_brain_debug_serves_its_answer_until_the_next_episode":
        P,
    "services/cerebellum/tests/test_cerebellum_closed_loop.py": P,
    "services/cerebellum/tests/test_cerebellum_frames.py": U,
    "services/cerebellum/tests/test_cerebellum_frames_closed_loop.py": P,
    "services/cerebellum/tests/test_cerebellum_hardening.py": U,
    "services/cerebellum/tests/test_cerebellum_hardening.py::test_a_dead_control_loop_goes_not_serving_and_exits_non_zero":
        P,
    "services/cerebellum/tests/test_cerebellum_hardening.py::test_a_fresh_process_exports_every_known_label_set_at_zero":
        P,
    "services/cerebellum/tests/test_cerebellum_hardening.py::test_probes_that_reset_their_connection_leave_no_traceback":
        P,
    "services/cerebellum/tests/test_cerebellum_hardening.py::test_settings_refuse_a_timeout_and_image_age_beyond_the_action_freshness":
        P,
    "services/cerebellum/tests/test_cerebellum_hardening.py::test_watchers_beyond_the_cap_are_refused_and_stop_still_answers":
        P,
    "services/cerebellum/tests/test_cerebellum_hardening.py::test_without_a_scan_no_lidar_field_is_set": P,
    "services/cerebellum/tests/test_cerebellum_lanes.py": P,
    "services/cerebellum/tests/test_cerebellum_limits.py": U,
    "services/cerebellum/tests/test_cerebellum_logic.py": U,
    "services/cerebellum/tests/test_cerebellum_realtime.py": P,
    "services/cerebellum/tests/test_cerebellum_reports.py": U,
    "services/cerebellum/tests/test_cerebellum_scan_faults.py": U,
    "services/cerebellum/tests/test_cerebellum_tasks.py": U,
    "services/cerebellum/tests/test_cerebellum_tasks.py::test_a_cerebellum_killed_mid_task_reports_it_interrupted_after_the_restart":
        P,
    "services/cerebellum/tests/test_cerebellum_tasks.py::test_a_task_goes_from_accepted_to_succeeded_and_the_robot_stops":
        P,
    "services/cerebellum/tests/test_cerebellum_tracking.py": U,
    "services/cerebellum/tests/test_cerebellum_units.py": U,
    # services/common
    "services/common/tests/test_common.py": U,
    "services/common/tests/test_common_shared.py": U,
    # services/gateway
    "services/gateway/tests/test_gateway_api.py": P,
    "services/gateway/tests/test_gateway_arm.py": U,
    "services/gateway/tests/test_gateway_browser.py": P,
    "services/gateway/tests/test_gateway_disconnect.py": P,
    "services/gateway/tests/test_gateway_exposure.py": U,
    "services/gateway/tests/test_gateway_parts.py": U,
    "services/gateway/tests/test_gateway_schemathesis.py": P,
    "services/gateway/tests/test_gateway_units.py": U,
    # services/sim
    "services/sim/tests/test_arm_compat.py": P,
    "services/sim/tests/test_arm_counters.py": U,
    "services/sim/tests/test_arm_grpc.py": P + R,
    "services/sim/tests/test_arm_realtime.py": P + R,
    "services/sim/tests/test_arm_scene.py": R,
    "services/sim/tests/test_arm_scene.py::test_every_scene_names_its_supports_and_a_workspace_over_them": P + R,
    "services/sim/tests/test_robot_bridge_grpc.py": U,
    "services/sim/tests/test_robot_bridge_grpc.py::test_a_robot_it_cannot_reach_exits_1_and_says_why": P + R,
    "services/sim/tests/test_robot_bridge_grpc.py::test_bad_flags_exit_2": P + R,
    "services/sim/tests/test_robot_bridge_grpc.py::test_bad_input_gets_the_sims_codes_and_the_bridge_keeps_serving":
        P + R,
    "services/sim/tests/test_robot_bridge_grpc.py::test_health_is_serving_once_the_robot_is_connected": P + R,
    "services/sim/tests/test_robot_bridge_grpc.py::test_send_action_round_trip_moves_the_arm": P + R,
    "services/sim/tests/test_robot_bridge_grpc.py::test_sigterm_ends_the_streams_and_disconnects_the_robot": P + R,
    "services/sim/tests/test_robot_bridge_grpc.py::test_the_cerebellum_drives_the_arm_through_the_bridge": P + R,
    "services/sim/tests/test_robot_bridge_grpc.py::test_the_spec_is_built_from_the_robots_features": P + R,
    "services/sim/tests/test_robot_bridge_grpc.py::test_the_stream_carries_named_upright_frames_and_the_state": P + R,
    "services/sim/tests/test_robot_bridge_robot.py": R,
    "services/sim/tests/test_sim_contacts.py": U,
    "services/sim/tests/test_sim_frames.py": U,
    "services/sim/tests/test_sim_frames_grpc.py": P,
    "services/sim/tests/test_sim_grpc.py": P,
    "services/sim/tests/test_sim_lanes.py": P,
    "services/sim/tests/test_sim_metrics.py": P,
    "services/sim/tests/test_sim_physics.py": U,
    "services/sim/tests/test_sim_scenarios.py": U,
    # tests/integration
    "tests/integration/test_integration_rule_brain_closed_loop.py": P,
    # tests/k8s
    "tests/k8s/test_k8s_bench_fleet.py": U,
    "tests/k8s/test_k8s_bench_fleet.py::test_k8s_bench_fleet_runs_a_robot_and_reports_its_cost": P,
    "tests/k8s/test_k8s_contract.py": P,
    "tests/k8s/test_k8s_manifests.py": U,
    # tests/learning
    "tests/learning/test_learning_act.py": P + T,
    # tests/stack
    "tests/stack/test_compose_file.py": U,
    "tests/stack/test_compose_file.py::test_compose_arm_override_combines_with_the_gpu_brain": P,
    "tests/stack/test_compose_file.py::test_compose_config_resolves": P,
    "tests/stack/test_compose_file.py::test_compose_entrypoint_turns_docker_secrets_into_env": P,
    "tests/stack/test_compose_file.py::test_compose_healthcheck_probe_answers_by_status_code": P,
    "tests/stack/test_compose_file.py::test_compose_healthcheck_probe_defaults_to_the_images_probe": P,
    "tests/stack/test_compose_file.py::test_compose_healthcheck_probe_reads_the_whole_answer_before_closing": P,
    "tests/stack/test_compose_file.py::test_grafana_start_refuses_without_a_password": P,
    "tests/stack/test_deploy_alertmanager.py": U,
    "tests/stack/test_deploy_alertmanager.py::test_deploy_alertmanager_config_is_valid": P,
    "tests/stack/test_deploy_alertmanager.py::test_deploy_alertmanager_start_writes_the_webhook_credential": P,
    "tests/stack/test_deploy_grafana.py": U,
    "tests/stack/test_deploy_grafana.py::test_deploy_grafana_brain_latency_is_no_data_not_nan_without_requests": P,
    "tests/stack/test_deploy_grafana.py::test_deploy_grafana_every_panel_query_is_valid_promql": P,
    "tests/stack/test_deploy_grafana.py::test_deploy_grafana_generator_help_prints_help_and_writes_nothing": P,
    "tests/stack/test_deploy_prometheus.py": U,
    "tests/stack/test_deploy_prometheus.py::test_deploy_prometheus_config_is_valid": P,
    "tests/stack/test_deploy_prometheus.py::test_deploy_prometheus_rule_test_catches_a_broken_rule": P,
    "tests/stack/test_deploy_prometheus.py::test_deploy_prometheus_rules_pass_their_unit_tests": P,
}

# Fixtures that start processes (package conftests): a test using one is `process`, whatever its file's tier.
PROCESS_FIXTURES = frozenset({
    "lockstep_sim", "realtime_sim", "stage2_sim", "arm_sim", "sim_launcher",          # services/sim
    "shared_lockstep_sim", "shared_realtime_sim",                                      # services/cerebellum
    "brain_factory", "rule_brain",                                                     # services/brain
    "robot", "arm_robot", "arm_gateway", "thinking_robot", "start_gateway", "open_gateway",  # services/gateway
    "stack",                                                                           # tests/
    "overlay", "rendered", "kubectl_bin",                                              # tests/k8s (kubectl)
})

# Programs a unit test may run in passing (ctypes.util.find_library runs ldconfig/gcc; none is a service).
INCIDENTAL = frozenset({"ldconfig", "ldconfig.real", "gcc", "cc", "ld", "objdump", "uname"})


def covers(key: str, nodeid: str) -> bool:
    """`key` (a directory, a file or file::test) covers the test `nodeid` (file::test[param], from the root)."""
    return nodeid == key or any(nodeid.startswith(key + sep) for sep in ("/", "::", "["))


def tiers_of(nodeid: str) -> tuple[str, ...] | None:
    """The markers of the longest TIERS entry covering `nodeid`; None if none does."""
    best = max((key for key in TIERS if covers(key, nodeid)), key=len, default=None)
    return TIERS[best] if best is not None else None


class UnitTierError(AssertionError):
    """A test marked `unit` started a process."""


def program_name(args: object) -> str:
    first = args[0] if isinstance(args, (list, tuple)) and args else str(args).split(" ", 1)[0]
    return os.path.basename(os.fsdecode(first)) if isinstance(first, (str, bytes, os.PathLike)) else str(first)


class UnitGuard:
    """While armed, subprocess.Popen refuses to start anything but INCIDENTAL programs."""

    def __init__(self) -> None:
        self.armed_for: str | None = None
        self._orig: Any = subprocess.Popen.__init__

    def install(self) -> None:
        guard, orig = self, self._orig

        def init(popen: Any, args: Any, *a: Any, **k: Any) -> None:
            name = program_name(args)
            if guard.armed_for is not None and name not in INCIDENTAL:
                raise UnitTierError(f"{guard.armed_for} is in the unit tier but starts `{name}`: give its file the "
                                    "`process` tier in cerebra/testsupport/tiers.py (TIERS)")
            orig(popen, args, *a, **k)

        subprocess.Popen.__init__ = init  # type: ignore[method-assign,assignment]

    def uninstall(self) -> None:
        subprocess.Popen.__init__ = self._orig  # type: ignore[method-assign]


class TiersPlugin:
    def __init__(self, root: Path) -> None:
        self.root = root
        self.untiered: set[str] = set()
        self.guard = UnitGuard()

    def pytest_configure(self, config: pytest.Config) -> None:
        self.guard.install()

    def pytest_unconfigure(self) -> None:
        self.guard.uninstall()

    @pytest.hookimpl(tryfirst=True)
    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:
        for item in items:
            try:
                rel = Path(item.path).resolve().relative_to(self.root).as_posix()
            except ValueError:
                continue
            marks = tiers_of(rel + item.nodeid[len(item.nodeid.split("::", 1)[0]):])
            if marks is None:
                self.untiered.add(rel)
                marks = P
            if item.get_closest_marker("compose") is not None:
                marks = ("compose",)
            elif "unit" in marks and (item.get_closest_marker("process") is not None
                                      or PROCESS_FIXTURES.intersection(getattr(item, "fixturenames", ()))):
                marks = tuple("process" if m == "unit" else m for m in marks)
            for name in marks:
                if item.get_closest_marker(name) is None:
                    item.add_marker(name)

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_setup(self, item: pytest.Item) -> Iterator[None]:
        return (yield from self._guarded(item))

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_call(self, item: pytest.Item) -> Iterator[None]:
        return (yield from self._guarded(item))

    def _guarded(self, item: pytest.Item) -> Iterator[None]:
        if item.get_closest_marker("unit") is None:
            return (yield)
        self.guard.armed_for = item.nodeid
        try:
            return (yield)
        finally:
            self.guard.armed_for = None

    def pytest_terminal_summary(self, terminalreporter: pytest.TerminalReporter) -> None:
        if self.untiered:
            terminalreporter.write_line(f"tiers: {len(self.untiered)} file(s) have no TIERS entry and ran as "
                                        f"`process`: {', '.join(sorted(self.untiered))}")
