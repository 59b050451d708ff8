"""Held-out variants of the task problems: each solves (verified here) or names the field to change.

Families of one-field and many-field variants of ``problems/panda_pick_place.toml`` (approach
and retreat offsets 0.02–0.12 m, segment durations 1.5–6 s, pick and place poses turned about
the base's z axis and raised or lowered) and of ``problems/armar_sequence.toml`` (other via
points and targets, other times). The truths are computed here from the returned motion: the
hand by forward kinematics at the recorded via times (the pose within the tolerance, the stops
at rest), the joint limits and the arm's velocity limits on a dense sampling (1 ms), the start
and the final target. A variant that does not solve must raise a PlannerError whose message
(or ProblemFileError key) names a field of the file to change.
"""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

import planner as pl
from planner.errors import PlannerError, ProblemFileError
from planner.problems.tasks import optimal
from planner.trajopt.via import VIA_SLACK

ROOT = Path(__file__).resolve().parents[1] / "problems"
#: What a solver error must name (a field to change), or the key a reach check names.
FIELDS = (
    "pick_place.durations",
    "pick_place.approach",
    "optimizer.duration",
    "via.t",
    "optimizer.knots",
    ": key '",
)


def _panda_text() -> str:
    """The shipped pick-and-place without its scene and expectations (the optimizer's row only)."""
    text = (ROOT / "panda_pick_place.toml").read_text()
    text = text.split("# Expectations")[0]
    text = text.replace('object = "Can1"', "")
    return text + textwrap.dedent(
        """
        [pick_place.object]
        kind = "cylinder"
        radius = 0.03
        length = 0.12
        position = [0.0, 0.0, 0.1]
        """
    )


def _set(text: str, key: str, value: str, *, after: str | None = None) -> str:
    """Replace the first ``key = ...`` line (after the line ``after`` when given)."""
    head, tail = ("", text) if after is None else text.split(after, 1)
    tail = re.sub(rf"^{re.escape(key)} = .*$", f"{key} = {value}", tail, count=1, flags=re.M)
    return tail if after is None else head + after + tail


def panda_variant(tmp_path, *, approach=0.10, retreat=0.10, durations=(4.0, 4.0, 2.0), turn=0.0, lift=0.0):
    """A variant file: ``turn`` [deg] about the base z axis of both poses, ``lift`` [m] on both."""
    text = _panda_text()
    text = _set(text, "durations", "[" + ", ".join(f"{d:g}" for d in durations) + "]")
    text = _set(text, "approach", f"{approach:g}")
    text = _set(text, "retreat", f"{retreat:g}")
    for key in ("[pick_place.pick]", "[pick_place.place]"):
        block = text.split(key, 1)[1]
        position = np.array(json.loads(re.search(r"position = (\[.*\])", block).group(1)))
        rpy = np.array(json.loads(re.search(r"rpy_deg = (\[.*\])", block).group(1)))
        c, s = np.cos(np.radians(turn)), np.sin(np.radians(turn))
        position = np.array(
            [c * position[0] - s * position[1], s * position[0] + c * position[1], position[2]]
        )
        position[2] += lift
        rpy[2] += turn  # roll-pitch-yaw: a turn about the base z axis adds to the yaw
        text = _set(text, "position", "[" + ", ".join(f"{x:.6f}" for x in position) + "]", after=key)
        text = _set(text, "rpy_deg", "[" + ", ".join(f"{x:.6f}" for x in rpy) + "]", after=key)
    path = tmp_path / f"panda_{approach:g}_{retreat:g}_{'_'.join(f'{d:g}' for d in durations)}_{turn:g}.toml"
    path.write_text(text)
    return path


def load(path):
    """The variant's problem, or skip the test when its URDF's data package is not installed."""
    from planner.problems.files import MissingDataPackage

    try:
        return pl.problems.load(str(path))
    except MissingDataPackage as exc:
        pytest.skip(str(exc))


def _angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def verify(problem, traj) -> None:
    """Check ``traj`` against the task by FK and dense sampling (module docstring)."""
    arm, task = problem.arm, problem.task
    records = traj.info["via"]
    assert len(records) == len(task.via)
    times = np.array([r["t"] for r in records])
    assert np.all(np.diff(times) > 0.0) and 0.0 < times[0] and times[-1] < task.duration
    q, qd, qdd = traj.at(times)[:3]
    for v, t, qi, vi, ai in zip(task.via, times, q, qd, qdd, strict=True):
        if v.t is not None:
            assert t == pytest.approx(v.t, abs=1e-12)
        H = arm.fk(qi)
        if v.kind == "q":
            assert np.max(np.abs(qi - v.value)) <= v.tol + VIA_SLACK
        else:
            p = v.value if v.kind == "position" else v.value[:3, 3]
            assert np.linalg.norm(H[:3, 3] - p) <= v.tol + VIA_SLACK
            if v.kind == "pose":
                assert _angle(v.value[:3, :3].T @ H[:3, :3]) <= v.rot_tol + VIA_SLACK
        if v.stop:
            assert np.max(np.abs(vi)) <= 1e-6 and np.max(np.abs(ai)) <= 1e-5
    dense = np.linspace(0.0, task.duration, int(round(task.duration / 1e-3)) + 1)
    Q, QD = traj.at(dense)[:2]
    assert np.all(Q >= arm.lower - 1e-9) and np.all(Q <= arm.upper + 1e-9)
    if arm.v_max is not None:  # min_jerk's default v_max: the arm's
        assert np.all(np.abs(QD) <= arm.v_max * (1.0 + 1e-9))
    np.testing.assert_allclose(Q[0], problem.q0, atol=1e-12)
    end = arm.fk(Q[-1])
    goal = task.target
    if goal.shape == (4, 4):
        assert np.linalg.norm(end[:3, 3] - goal[:3, 3]) <= VIA_SLACK
        assert _angle(goal[:3, :3].T @ end[:3, :3]) <= VIA_SLACK
    else:
        assert np.linalg.norm(end[:3, 3] - goal) <= VIA_SLACK
    assert np.max(np.abs(QD[-1])) <= 1e-6


def solved_or_named(path) -> str:
    """Load and solve ``path``: "solved" (verified) or the field the error names."""
    try:
        problem = load(path)
        traj = optimal(problem, problem.task)
    except ProblemFileError as exc:
        assert exc.key, str(exc)
        return exc.key
    except PlannerError as exc:
        named = [f for f in FIELDS if f in str(exc)]
        assert named, f"{type(exc).__name__} names no field: {exc}"
        return named[0]
    verify(problem, traj)
    return "solved"


def test_the_reviewers_variant_solves_on_its_grid(tmp_path):
    """Approach 0.06 m / retreat 0.08 m: solved (and verified) on its 21 knots.

    Its free via times once started 0.1–0.14 s from the stops (within an interval), where no
    guess keeps v_max and IPOPT found no feasible point: then it took the 41-knot grid.
    """
    problem = load(panda_variant(tmp_path, approach=0.06, retreat=0.08))
    assert problem.task.knots == 21
    traj = optimal(problem, problem.task)
    assert traj.info["knots_tried"] == [21] and traj.info["knots"] == 21
    verify(problem, traj)


@pytest.mark.slow
def test_a_task_infeasible_on_every_grid_names_the_durations(tmp_path):
    """A 0.5 s reach of joint 5 by 2.8 rad (v_max 2.61 rad/s): no grid helps; the error says what to do.

    The reach's lower bound at the velocity limits (tests/test_problems_bounds.py checks it)
    exceeds 0.5 s: the error names that segment and only the durations.
    """
    problem = load(panda_variant(tmp_path, durations=(0.5, 4.0, 2.0)))
    with pytest.raises(pl.errors.PlannerError, match="lengthen pick_place.durations") as info:
        optimal(problem, problem.task)
    assert f"{problem.task.knots} knots: IPOPT found no feasible" in str(info.value)
    assert "segment 1 (0–0.5 s) needs ≥ 1.2" in str(info.value) and "(given 0.5 s)" in str(info.value)
    assert "pick_place.approach" not in str(info.value) and "optimizer.knots" not in str(info.value)


def test_the_grids_refined_and_the_error(tmp_path, armar_problem, monkeypatch):
    """K, 2K − 1, 4K − 3 (the stops stay on knots), then an error naming the fields and each grid's error."""
    import planner.trajopt as trajopt

    problem = armar_problem
    tried = []

    def infeasible(*args, knots, **kwargs):
        tried.append(knots)
        raise pl.errors.InfeasibleProblem("no", status="Infeasible_Problem_Detected", solver="ipopt")

    monkeypatch.setattr(trajopt, "min_jerk", infeasible)
    with pytest.raises(pl.errors.InfeasibleProblem, match="lengthen optimizer.duration") as info:
        optimal(problem, problem.task)
    K = problem.task.knots
    assert tried == [K, 2 * K - 1, 4 * K - 3] and "raise optimizer.knots" in str(info.value)
    assert "(via.t)" in str(info.value) and f"{4 * K - 3} knots: no" in str(info.value)
    assert info.value.status == "Infeasible_Problem_Detected"
    stops = [v.t for v in problem.task.via if v.stop]
    steps = np.array(stops) * (np.array(tried)[:, None] - 1) / problem.task.duration
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)

    def stalls(*args, knots, **kwargs):
        tried.append(knots)
        raise pl.errors.NotConverged("stalled", status="Maximum_Iterations_Exceeded")

    tried.clear()
    monkeypatch.setattr(trajopt, "min_jerk", stalls)
    with pytest.raises(pl.errors.NotConverged, match="stalled.*lengthen optimizer.duration") as info:
        optimal(problem, problem.task)
    assert tried == [K, 2 * K - 1, 4 * K - 3] and info.value.status == "Maximum_Iterations_Exceeded"


@pytest.fixture
def armar_problem():
    return pl.problems.load(str(ROOT / "armar_sequence.toml"))


def _panda_family(seed: int, count: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        out.append(
            {
                "approach": float(np.round(rng.uniform(0.02, 0.12), 3)),
                "retreat": float(np.round(rng.uniform(0.02, 0.12), 3)),
                "durations": tuple(float(x) for x in rng.integers(3, 13, size=3) / 2.0),  # 1.5–6 s
                "turn": float(np.round(rng.uniform(-30.0, 30.0), 1)),
                "lift": float(np.round(rng.uniform(-0.05, 0.05), 3)),
            }
        )
    return out


ONE_FIELD = [{"approach": a, "retreat": r} for a in (0.02, 0.06, 0.12) for r in (0.02, 0.08, 0.12)] + [
    {"durations": d} for d in ((3.0, 5.0, 2.5), (1.5, 1.5, 1.5), (6.0, 6.0, 6.0), (2.0, 6.0, 1.5))
]


@pytest.mark.slow
@pytest.mark.parametrize("variant", ONE_FIELD, ids=str)
def test_one_field_panda_variants_solve_or_name_the_field(tmp_path, variant):
    assert solved_or_named(panda_variant(tmp_path, **variant)) in ("solved", *FIELDS)


@pytest.mark.slow
@pytest.mark.parametrize("variant", _panda_family(22, 16), ids=str)
def test_panda_family_solves_or_names_the_field(tmp_path, variant):
    assert solved_or_named(panda_variant(tmp_path, **variant)) in ("solved", *FIELDS)


def armar_variant(tmp_path, rng) -> Path:
    """The shipped sequence with its via points and target moved by up to 5 cm, its times redrawn."""
    text = (ROOT / "armar_sequence.toml").read_text().split("# Expectations")[0]
    duration = float(rng.integers(20, 41) / 10.0)  # 2–4 s
    t1 = float(np.round(rng.uniform(0.2, 0.4) * duration, 1))
    t2 = float(np.round(rng.uniform(0.5, 0.65) * duration, 1))
    text = _set(text, "duration", f"{duration:g}")
    text = _set(text, "t", f"{t1:g}")
    text = _set(text, "t", f"{t2:g}", after="t = " + f"{t1:g}")
    head, rest = text.split("[[via]]", 1)
    blocks = ("[[via]]" + rest).split("\n")
    for k, line in enumerate(blocks):
        if line.startswith("position = "):
            p = np.array(json.loads(line.split("=", 1)[1])) + rng.uniform(-0.05, 0.05, 3)
            blocks[k] = "position = [" + ", ".join(f"{x:.4f}" for x in p) + "]"
    path = tmp_path / f"armar_{rng.integers(1 << 30)}.toml"
    path.write_text(head + "\n".join(blocks))
    return path


def test_armar_sequence_variants_fast(tmp_path):
    rng = np.random.default_rng(7)
    outcomes = [solved_or_named(armar_variant(tmp_path, rng)) for _ in range(2)]
    assert set(outcomes) <= {"solved", *FIELDS}


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(12))
def test_armar_sequence_family_solves_or_names_the_field(tmp_path, seed):
    rng = np.random.default_rng(100 + seed)
    assert solved_or_named(armar_variant(tmp_path, rng)) in ("solved", *FIELDS)
