"""Eval scoring on hand-made trajectories: outcome, SPL, time to goal, collisions, decision shares."""

from __future__ import annotations

import math

import pytest

from cerebra.cli import evalmetrics as em


def _trace(samples, contacts=(), ticks=(), shortest=1.35, limit=60.0) -> em.Trace:
    """Target at (1, 0), radius 0.1, reach 0.55: reached when x >= 0.35 on the x axis and at rest."""
    return em.Trace("stage1", 7, "ep", 1.0, 0.0, 0.1, 0.55, limit, shortest, start=(-1.0, 0.0, 0.0),
                    samples=list(samples), contacts=list(contacts), ticks=list(ticks))


def _drive_straight(v: float, t_stop: float, dt: float = 0.1, x0: float = -1.0, until: float = 20.0):
    """Drive along +x at v until t_stop, then stand still (v = 0) until `until`."""
    out, x, t = [], x0, 0.0
    while t <= until + 1e-9:
        moving = t < t_stop - 1e-9
        out.append(em.Sample(round(t, 6), x, 0.0, 0.0, v if moving else 0.0, 0.0))
        if moving:
            x += v * dt
        t += dt
    return out


def test_straight_success_has_spl_one_and_time_of_first_rest_in_reach() -> None:
    # 0.2 m/s for 7 s -> x = 0.4 (within reach: 1 - 0.4 - 0.1 = 0.5 <= 0.55), at rest from t = 7.0.
    trace = _trace(_drive_straight(0.2, 7.0), shortest=1.35)
    r = em.score(trace)
    assert r.outcome == "success" and r.success
    assert r.time_to_goal_s == pytest.approx(7.0)
    assert r.path_length_m == pytest.approx(1.4)
    assert r.spl == pytest.approx(1.35 / 1.4, abs=1e-3)
    assert r.collisions == 0 and r.final_distance_m == pytest.approx(0.5)


def test_moving_through_the_reach_region_is_not_success() -> None:
    # Never stops: passes the target region at speed, then stops far beyond... at x = 2.0 (out of reach).
    samples = _drive_straight(0.2, 15.0)
    r = em.score(_trace(samples, limit=20.0))
    assert r.outcome == "timeout" and not r.success and r.spl == 0.0 and r.time_to_goal_s is None
    assert r.sim_s == pytest.approx(20.0)


def test_detour_lowers_spl_in_proportion() -> None:
    # A path twice as long as the shortest one: SPL 0.5.
    pts = [(-1.0, 0.0), (-1.0, 1.0), (0.35, 1.0), (0.35, 0.0)]
    samples, t = [], 0.0
    for (ax, ay), (bx, by) in zip(pts, pts[1:], strict=False):
        for k in range(10):
            samples.append(em.Sample(round(t, 6), ax + (bx - ax) * k / 10, ay + (by - ay) * k / 10, 0, 0.1, 0))
            t += 0.1
    samples.append(em.Sample(round(t, 6), 0.35, 0.0, 0.0, 0.0, 0.0))
    total = 1.0 + 1.35 + 1.0
    r = em.score(_trace(samples, shortest=total / 2))
    assert r.success and r.path_length_m == pytest.approx(total)
    assert r.spl == pytest.approx(0.5, abs=1e-3)


def test_shorter_than_shortest_path_is_capped_at_one() -> None:
    assert em.spl_term(True, 2.0, 1.9) == 1.0
    assert em.spl_term(False, 2.0, 2.0) == 0.0
    assert em.spl_term(True, math.inf, 2.0) == 0.0


def test_collision_ends_the_episode_and_is_attributed_by_speed() -> None:
    samples = _drive_straight(0.2, 7.0)
    wall = em.Contact(3.05, "wall_north", moving=False)
    r = em.score(_trace(samples, contacts=[wall, em.Contact(9.0, "obstacle_1")]))
    assert r.outcome == "collision" and not r.success and r.spl == 0.0
    assert r.sim_s == pytest.approx(3.05)
    assert r.collisions == 1 and r.collided_with == ["wall_north"] and r.collisions_caused == 1
    # Path only up to the contact.
    assert r.path_length_m == pytest.approx(0.6)


def test_moving_obstacle_hitting_a_stopped_robot_is_not_robot_caused() -> None:
    samples = [em.Sample(round(0.1 * k, 6), -1.0, 0.0, 0.0, 0.0, 0.3) for k in range(100)]  # turning in place
    hit = em.Contact(4.02, "obstacle_0", moving=True, robot_v=(0.0, 0.0), other_v=(-0.3, 0.0), normal=(1.0, 0.0))
    r = em.score(_trace(samples, contacts=[hit]))
    assert r.outcome == "collision" and r.collisions == 1
    assert r.collisions_caused == 0 and r.contacts_by_moving_obstacle == 1
    summary = em.summarize([r])
    assert summary["collisions_robot_caused"] == 0 and summary["contacts_by_moving_obstacle"] == 1


@pytest.mark.parametrize(("robot_v", "other_v", "normal", "caused"), [
    ((0.2, 0.0), (0.0, 0.0), (1.0, 0.0), True),     # drove into a standing obstacle
    ((0.0, 0.0), (-0.3, 0.0), (1.0, 0.0), False),   # stood still, the obstacle came
    ((-0.1, 0.0), (-0.3, 0.0), (1.0, 0.0), False),  # backing away, the obstacle was faster
    ((0.1, 0.0), (-0.3, 0.0), (1.0, 0.0), False),   # both closing, the obstacle faster
    ((0.3, 0.0), (-0.1, 0.0), (1.0, 0.0), True),    # both closing, the robot faster
    ((0.1, 0.0), (-0.1, 0.0), (1.0, 0.0), True),    # equal closing speeds: the robot's (>=)
    ((0.015, 0.0), (0.0, 0.0), (1.0, 0.0), False),  # creeping: under 0.02 m/s along the normal
    ((0.0, 0.2), (0.0, 0.0), (1.0, 0.0), False),    # driving past, sideways to the normal
    ((0.0, 0.2), (0.0, 0.0), (0.0, 1.0), True),     # the same velocity toward a body to the left
])
def test_robot_caused_is_decided_by_closing_speeds_along_the_normal(
        robot_v: tuple[float, float], other_v: tuple[float, float], normal: tuple[float, float],
        caused: bool) -> None:
    assert em.robot_caused(robot_v, other_v, normal) is caused


def test_a_wall_contact_is_always_the_robots() -> None:
    wall = em.Contact(1.0, "wall_north", moving=False)  # the robot turned a corner into it
    assert em.collision_caused(wall)


def test_contact_after_success_does_not_count() -> None:
    r = em.score(_trace(_drive_straight(0.2, 7.0), contacts=[em.Contact(12.0, "obstacle_2")]))
    assert r.success and r.collisions == 0


def test_decision_shares_count_ticks_before_the_end() -> None:
    ticks = [em.Tick(round(0.1 * k, 6), "brain" if k % 4 else "hard_avoid") for k in range(200)]
    r = em.score(_trace(_drive_straight(0.2, 7.0), ticks=ticks))
    assert r.ticks == 70  # ticks at t = 0.0 .. 6.9 drove the robot to rest at t = 7.0
    s = em.summarize([r])
    assert s["decision_share"] == {"hard_avoid": pytest.approx(18 / 70, abs=1e-4),
                                   "brain": pytest.approx(52 / 70, abs=1e-4)}


def test_summary_over_episodes() -> None:
    ok = em.score(_trace(_drive_straight(0.2, 7.0)))
    crash = em.score(_trace(_drive_straight(0.2, 7.0), contacts=[em.Contact(2.0, "obstacle_0")]))
    slow = em.score(_trace(_drive_straight(0.0, 0.0), limit=10.0))
    ok.brain_latency_ms, crash.brain_latency_ms = [10.0, 20.0, 30.0], [40.0]
    s = em.summarize([ok, crash, slow])
    assert s["episodes"] == 3
    assert s["success_rate"] == pytest.approx(1 / 3, abs=1e-4)
    assert s["collisions"] == 1 and s["collisions_per_episode"] == pytest.approx(1 / 3, abs=1e-4)
    assert s["timeouts"] == 1 and s["collision_episodes"] == 1
    assert s["spl"] == pytest.approx((1.35 / 1.4) / 3, abs=1e-3)
    assert s["mean_time_to_goal_s"] == pytest.approx(7.0)
    assert s["brain_latency_ms_p50"] == pytest.approx(25.0) and s["brain_latency_ms_p95"] == pytest.approx(38.5)
    assert s["sim_s"] == pytest.approx(7.0 + 2.0 + 10.0)


def test_percentile_matches_numpy() -> None:
    import numpy as np

    xs = [5.0, 1.0, 9.0, 3.0, 7.0, 2.0]
    for q in (0, 50, 95, 100):
        assert em.percentile(xs, q) == pytest.approx(float(np.percentile(xs, q)))
    assert em.percentile([], 50) is None


def test_plot_draws_every_episode(tmp_path) -> None:
    from cerebra.cli.evalplot import plot_episodes
    from cerebra.testsupport.arena import make_arena, make_box, make_cylinder

    arena = make_arena(2.0, 2.0, start=(-1.0, 0.0, 0.0), target=(1.0, 0.0),
                       obstacles=[make_cylinder("obstacle_0", 0.0, 1.0, 0.15), make_box("obstacle_1", 0, -1, 0.2, 0.1, 0.5)])
    ok = em.score(_trace(_drive_straight(0.2, 7.0)))
    crash = em.score(_trace(_drive_straight(0.2, 7.0), contacts=[em.Contact(2.0, "obstacle_0")]))
    path = tmp_path / "plot.png"
    plot_episodes([(arena, ok), (arena, crash)], str(path), title="test")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_the_brains_done_beside_the_ground_truth_precision_and_recall() -> None:
    """A done at the arrival agrees; a done where the robot never arrived is a false done; a success the brain
    never called is a missed one; a done long after the end does not count."""
    arrived = _drive_straight(0.2, 7.0)                      # reached at t = 7.0
    short = _drive_straight(0.2, 3.0)                        # stops at x = -0.4: never in reach
    true_done = em.score(em.Trace(**{**_trace(arrived).__dict__, "brain_done": (6.9, "target reached")}))
    false_done = em.score(em.Trace(**{**_trace(short, limit=10.0).__dict__, "brain_done": (3.0, "target reached")}))
    missed = em.score(_trace(arrived))
    late = em.score(em.Trace(**{**_trace(arrived).__dict__, "brain_done": (7.0 + em.DONE_GRACE_S + 0.5, "late")}))
    silent_fail = em.score(_trace(short, limit=10.0))
    assert (true_done.brain_done, true_done.done_reason, true_done.done_agrees) == (True, "target reached", True)
    assert (false_done.success, false_done.brain_done, false_done.done_agrees) == (False, True, False)
    assert (missed.brain_done, missed.done_agrees) == (False, False) and not late.brain_done
    assert silent_fail.done_agrees
    d = em.summarize([true_done, false_done, missed, late, silent_fail])["done"]
    assert d == {"said": 2, "true": 1, "false": 1, "missed": 2, "precision": 0.5, "recall": pytest.approx(1 / 3, abs=1e-4),
                 "agree": 2}
    from cerebra.cli.evalreport import done_line, done_mark
    assert [done_mark(r) for r in (true_done, false_done, missed, silent_fail)] == ["yes", "FALSE", "MISSED", "no"]
    line = done_line({"done": d}, 5)
    assert line.startswith("brain's done: agrees with the ground truth on 2/5, precision 50.0% recall 33.3%")
    assert "said done 1 times before arriving" in line
