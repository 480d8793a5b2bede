"""The elbow-circle IK reproduces its targets on every bundled robot, exactly where the shoulder is spherical."""

from __future__ import annotations

import os
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import arm_cases, random_arm_q, swivel_of

import kinretarget as kr
from kinretarget.errors import InvalidInputError
from kinretarget.ik import PinocchioDampedLeastSquares, Status
from kinretarget.ik.mink_refiner import MinkRefiner

N_TARGETS = 10_000
EXACT = 1e-9  # [m] spherical arms: closed form
REFINED = 1e-6  # [m] offset shoulders after refinement


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@pytest.mark.parametrize(("name", "side"), arm_cases())
def test_batch_reproduces_random_reachable_targets(robots: dict[str, kr.Robot], name: str, side: str) -> None:
    arm = robots[name].arms[side]
    q_true = random_arm_q(arm, N_TARGETS, seed=zlib.crc32(f"{name}-{side}".encode()))  # hash() varies per run
    targets, _ = arm.forward_fast(q_true)
    sol = arm.solve(targets)  # one batch
    assert sol.q.shape == (N_TARGETS, 4) and np.isfinite(sol.q).all()
    wrist, elbow = arm.forward(sol.q)  # Pinocchio forward kinematics
    err = np.linalg.norm(wrist - targets, axis=1)
    if arm.spherical:
        assert sol.reached.all(), "every target came from a configuration, so none is out of reach"
        assert err.max() < EXACT
        assert (sol.iterations == 0).all()
        # both bones keep their lengths and the elbow lies on the elbow circle (law of cosines)
        np.testing.assert_allclose(np.linalg.norm(elbow - arm.shoulder, axis=1), arm.upper_arm_length, atol=EXACT)
        np.testing.assert_allclose(np.linalg.norm(wrist - elbow, axis=1), arm.forearm_length, atol=EXACT)
        d = np.linalg.norm(targets - arm.shoulder, axis=1)
        n = (targets - arm.shoulder) / d[:, None]
        b = (d**2 + arm.upper_arm_length**2 - arm.forearm_length**2) / (2 * d)
        np.testing.assert_allclose(np.einsum("ij,ij->i", elbow - arm.shoulder, n), b, atol=EXACT)
        np.testing.assert_allclose(sol.elbow, elbow, atol=EXACT)
    else:
        converged = (sol.status & Status.NOT_CONVERGED) == 0
        # offset shoulders: the refinement reaches (almost) all of them; the rest are flagged
        assert converged.mean() > 0.999
        assert sol.reached.mean() > 0.999
        ok = converged & sol.reached
        assert err[ok].max() < REFINED
        # the refiner's own error estimate, to the refinement's last step (1e-8 m: it ends near 1e-8 m)
        np.testing.assert_allclose(sol.error[ok], err[ok], atol=1e-8)
        assert (sol.status[~ok] != 0).all()


@pytest.mark.parametrize(("name", "side"), arm_cases())
def test_explicit_swivel_is_respected(robots: dict[str, kr.Robot], name: str, side: str) -> None:
    arm = robots[name].arms[side]
    q_true = random_arm_q(arm, 500, seed=7)
    targets, elbows = arm.forward_fast(q_true)
    rng = np.random.default_rng(3)
    if arm.spherical:
        psi = rng.uniform(-np.pi, np.pi, 500)
        sol = arm.solve(targets, swivel=psi)
        wrist, elbow = arm.forward(sol.q)
        assert np.abs(_wrap(swivel_of(arm, wrist, elbow) - psi)).max() < 1e-8
        assert np.abs(_wrap(sol.swivel - psi)).max() < 1e-12
    else:
        # an offset arm can hold a feasible swivel: the one the sampled configuration had
        psi = swivel_of(arm, targets, elbows)
        sol = arm.solve(targets, swivel=psi)
        ok = sol.status == 0
        assert ok.mean() > 0.95  # the rest are flagged SWIVEL_MOVED (a restart found another basin)
        wrist, elbow = arm.forward(sol.q[ok])
        assert np.abs(_wrap(swivel_of(arm, wrist, elbow) - psi[ok])).max() < 1e-6
        np.testing.assert_allclose(wrist, targets[ok], atol=REFINED)


@pytest.mark.parametrize(("name", "side"), [c for c in arm_cases() if c[0] not in ("talos", "g1")])
def test_a_valid_configuration_is_found_inside_the_limits(robots: dict[str, kr.Robot], name: str, side: str) -> None:
    # with the swivel of an in-limits configuration, the branch choice must return one inside the limits
    arm = robots[name].arms[side]
    q_true = random_arm_q(arm, 2000, seed=11)
    targets, elbows = arm.forward_fast(q_true)
    sol = arm.solve(targets, swivel=swivel_of(arm, targets, elbows))
    assert sol.within_limits.all()
    assert ((sol.status & Status.OUTSIDE_LIMITS) == 0).all()
    assert (sol.q >= arm.lower - 1e-9).all() and (sol.q <= arm.upper + 1e-9).all()


@pytest.mark.parametrize("name", ["human", "icub", "romeo", "hoap", "cog", "simple_humanoid"])
def test_swivel_zero_is_the_lowest_elbow(robots: dict[str, kr.Robot], name: str) -> None:
    arm = robots[name].arms["left"]
    targets, _ = arm.forward_fast(random_arm_q(arm, 200, seed=5))
    low = arm.solve(targets, swivel=0.0)
    for psi in np.linspace(-np.pi, np.pi, 13):
        other = arm.solve(targets, swivel=psi)
        assert (low.elbow[:, 2] <= other.elbow[:, 2] + 1e-12).all()


@pytest.mark.parametrize("name", ["human", "icub", "talos"])
def test_unreachable_targets_clamp_and_say_so(robots: dict[str, kr.Robot], name: str) -> None:
    arm = robots[name].arms["left"]
    rng = np.random.default_rng(2)
    direction = rng.normal(size=(200, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    # an offset shoulder reaches past the idealised reach by up to twice its offset
    far = arm.shoulder + direction * (1.5 * arm.reach[1] + 2 * arm.shoulder_offset)
    sol = arm.solve(far)
    assert not sol.reached.any()
    assert ((sol.status & Status.CLAMPED) != 0).all()
    assert np.isfinite(sol.q).all()
    wrist, _ = arm.forward(sol.q)
    # the solution reaches the wrist it reports, on the outer shell of the reachable space
    np.testing.assert_allclose(wrist, sol.wrist, atol=REFINED if not arm.spherical else EXACT)
    if arm.spherical:
        np.testing.assert_allclose(np.linalg.norm(sol.wrist - arm.shoulder, axis=1), arm.reach[1], atol=1e-12)
        # the clamped wrist is on the line from the shoulder to the target
        np.testing.assert_allclose(np.cross(sol.wrist - arm.shoulder, direction), 0.0, atol=1e-12)
    if arm.spherical:  # an offset shoulder may reach its idealised centre
        close = arm.solve(arm.shoulder + direction * 0.5 * arm.reach[0])
        assert not close.reached.any() and np.isfinite(close.q).all()


@pytest.mark.parametrize("name", ["human", "romeo", "hoap", "icub"])
def test_previous_picks_the_nearest_elbow_axis(robots: dict[str, kr.Robot], name: str) -> None:
    arm = robots[name].arms["left"]
    model, data = robots[name].model, robots[name].model.createData()
    q_prev = random_arm_q(arm, 50, seed=9)
    targets, _ = arm.forward_fast(random_arm_q(arm, 50, seed=10))

    def elbow_axis(q_arm: np.ndarray) -> np.ndarray:
        q = arm.configuration(q_arm)
        pin.computeJointJacobians(model, data, q)
        J = pin.getJointJacobian(model, data, arm.joint_ids[3], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.asarray(J[3:, arm.v_index[3]])

    sol = arm.solve(targets, previous=q_prev)
    for i in range(50):
        n = targets[i] - arm.shoulder
        n /= np.linalg.norm(n)
        x_prev = elbow_axis(q_prev[i])
        x_prev_perp = x_prev - (x_prev @ n) * n
        if np.linalg.norm(x_prev_perp) < 1e-3:
            continue  # the previous axis along the target: any swivel is as near
        # 003 step 3: the new axis, projected on the circle plane, is the previous one projected
        x_new = elbow_axis(sol.q[i])
        x_new_perp = x_new - (x_new @ n) * n
        cos = x_new_perp @ x_prev_perp / np.linalg.norm(x_new_perp) / np.linalg.norm(x_prev_perp)
        assert cos == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("name", ["human", "romeo", "icub", "hoap", "talos", "g1"])
def test_smooth_path_gives_smooth_joints(robots: dict[str, kr.Robot], name: str) -> None:
    # a smooth motion inside the limits, seen only through its wrist path
    arm = robots[name].arms["left"]
    t = np.linspace(0.0, 2.0 * np.pi, 400)[:, None]
    mid = 0.5 * (arm.lower + arm.upper)
    amp = 0.25 * (arm.upper - arm.lower)
    q_motion = mid + amp * np.sin(t + np.array([0.0, 1.0, 2.0, 3.0]))
    path, _ = arm.forward_fast(q_motion)
    q_prev = q_motion[0]
    qs = []
    for p in path:
        sol = arm.solve(p, previous=q_prev)
        assert sol.status & (Status.NOT_CONVERGED | Status.CLAMPED) == 0
        q_prev = sol.q
        qs.append(sol.q)
    q = np.array(qs)
    motion_step = np.abs(np.diff(q_motion, axis=0)).max()
    wrist, elbow = arm.forward(q)
    np.testing.assert_allclose(wrist, path, atol=REFINED)
    # the elbow never flips: it moves about as far as the wrist does per frame
    wrist_step = np.linalg.norm(np.diff(path, axis=0), axis=1).max()
    assert np.linalg.norm(np.diff(elbow, axis=0), axis=1).max() < 3.0 * wrist_step
    # and while the solution stays clear of the limits the joints follow continuously: there the
    # continuous branch cannot have left the limits, so a jump would be a wrong branch choice (near a
    # limit, 003's previous-elbow-axis rule may leave them; moving the swivel is the pose selector's job)
    margin = 5.0 * motion_step
    clear = np.all((q > arm.lower + margin) & (q < arm.upper - margin), axis=1)
    both = clear[:-1] & clear[1:]
    assert both.mean() > 0.3
    step = np.abs(np.diff(q, axis=0))[both].max()
    assert step < 10.0 * motion_step, f"a joint jumped by {step:.3f} rad (the motion moves {motion_step:.3f} per frame)"


@pytest.mark.parametrize("name", ["human", "romeo", "talos", "g1"])
def test_single_call_equals_batch(robots: dict[str, kr.Robot], name: str) -> None:
    arm = robots[name].arms["right"]
    targets, _ = arm.forward_fast(random_arm_q(arm, 20, seed=4))
    batch = arm.solve(targets, swivel=0.4)
    for i in range(20):
        one = arm.solve(targets[i], swivel=0.4)
        assert one.q.shape == (4,) and one.elbow.shape == (3,) and one.swivel.shape == ()
        # refined arms stop once the wrist is within 1e-10 m, so their joints agree to ~1e-6 rad
        np.testing.assert_allclose(one.q, batch.q[i], atol=1e-9 if arm.spherical else 1e-5)
        assert int(one.status) == int(batch.status[i])


def test_leading_dimensions_are_kept(robots: dict[str, kr.Robot]) -> None:
    arm = robots["hoap"].arms["left"]
    targets, _ = arm.forward_fast(random_arm_q(arm, 24, seed=1))
    grid = targets.reshape(2, 3, 4, 3)
    sol = arm.solve(grid, swivel=np.zeros((3, 1)))
    assert sol.q.shape == (2, 3, 4, 4) and sol.status.shape == (2, 3, 4)
    np.testing.assert_allclose(sol.q.reshape(-1, 4), arm.solve(targets, swivel=0.0).q, atol=0)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_pinocchio_and_mink_refiners_agree(robots: dict[str, kr.Robot], name: str) -> None:
    robot = robots[name]
    arm = robot.arms["left"]
    targets, _ = arm.forward_fast(random_arm_q(arm, 8, seed=21))
    for refiner in (PinocchioDampedLeastSquares(), MinkRefiner(robot)):
        sol = arm.solve(targets, swivel=0.0, refiner=refiner)
        ok = sol.status & Status.NOT_CONVERGED == 0
        assert ok.mean() >= 0.75
        wrist, _ = arm.forward(sol.q[ok])
        np.testing.assert_allclose(wrist, targets[ok], atol=REFINED)


@pytest.mark.parametrize(("name", "side"), arm_cases())
def test_screw_model_equals_pinocchio(robots: dict[str, kr.Robot], name: str, side: str) -> None:
    # the compiled forward kinematics the refinement runs on is Pinocchio's, to rounding
    arm = robots[name].arms[side]
    q = random_arm_q(arm, 300, seed=13)
    w_fast, e_fast = arm.forward_fast(q)
    w_pin, e_pin = arm.forward(q)
    np.testing.assert_allclose(w_fast, w_pin, atol=1e-12)
    np.testing.assert_allclose(e_fast, e_pin, atol=1e-12)


def test_configuration_writes_arm_values(robots: dict[str, kr.Robot]) -> None:
    robot = robots["talos"]
    arm = robot.arms["left"]
    q_arm = random_arm_q(arm, 3, seed=0)
    q = arm.configuration(q_arm)
    assert q.shape == (3, robot.model.nq)
    np.testing.assert_array_equal(q[:, arm.q_index], q_arm)
    other = np.setdiff1d(np.arange(robot.model.nq), arm.q_index)
    np.testing.assert_array_equal(q[:, other], np.broadcast_to(arm.q_reference[other], (3, other.size)))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q[1])
    wrist, _ = arm.forward(q_arm[1])
    np.testing.assert_allclose(data.oMf[arm.wrist_frame_id].translation, wrist, atol=1e-12)


@pytest.mark.parametrize(
    "bad",
    [
        [np.nan, 0.0, 0.0],
        [np.inf, 0.0, 0.0],
        [0.1, 0.2],
        [[0.1, 0.2, 0.3, 0.4]],
        3.0,
        "wrist",
    ],
)
def test_bad_targets_raise(robots: dict[str, kr.Robot], bad: object) -> None:
    with pytest.raises(InvalidInputError):
        robots["human"].arms["left"].solve(bad)  # type: ignore[arg-type]


def test_bad_swivel_and_previous_raise(robots: dict[str, kr.Robot]) -> None:
    arm = robots["human"].arms["left"]
    target = arm.shoulder + np.array([0.2, 0.1, -0.2])
    with pytest.raises(InvalidInputError, match="swivel"):
        arm.solve(target, swivel=np.nan)
    with pytest.raises(InvalidInputError, match="previous"):
        arm.solve(target, previous=[0.0, 0.0])
    with pytest.raises(InvalidInputError, match="previous"):
        arm.solve(np.stack([target, target]), previous=np.zeros((3, 4)))
    with pytest.raises(InvalidInputError, match="NaN"):
        arm.solve(target, previous=[0.0, np.nan, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 4\)"):
        arm.forward([0.0, 0.0, 0.0])


def test_compiled_kernels_are_cached_per_version_of_the_sources(tmp_path: Path) -> None:
    """A kernel that inlines a function of another file must not outlive an edit of that file."""
    import numba

    from kinretarget.ik.kernel import nearest_turn
    from kinretarget.jit import kernel_cache_dir, kernel_folder, sources_tag

    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    tag = sources_tag([a, b])
    assert tag == sources_tag([a, b]) and len(tag) == 16
    b.write_text("y = 3\n")  # the other file changes: so does the folder
    assert sources_tag([a, b]) != tag
    folder = kernel_cache_dir()
    assert folder.parent.name == "numba" and kernel_folder() == folder
    # the folder is given to each kernel: numba's process-wide setting stays the user's (none here)
    assert nearest_turn._cache._cache_path.startswith(str(folder))
    assert os.environ.get("NUMBA_CACHE_DIR", "") == numba.config.CACHE_DIR


def _run(code: str, cache: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "KINRETARGET_CACHE": str(cache)}
    env.pop("NUMBA_CACHE_DIR", None)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)


_KERNEL = (
    "import numba; from kinretarget.ik.kernel import nearest_turn; "
    "from kinretarget.jit import kernel_folder; "
    "print(nearest_turn(7.0, 0.5, -10.0, 10.0)); print(kernel_folder())"
)


def test_a_damaged_compiled_kernel_is_compiled_again_not_a_failure_on_every_run(tmp_path: Path) -> None:
    first = _run(_KERNEL, tmp_path)
    assert first.returncode == 0, first.stderr
    value, folder = first.stdout.split()
    index = sorted(Path(folder).rglob("kernel.nearest_turn-*.nbi"))
    data = sorted(Path(folder).rglob("kernel.nearest_turn-*.nbc"))
    assert index and data
    index[0].write_bytes(index[0].read_bytes()[:20])  # truncated, as by a full disk or a killed writer
    data[0].write_bytes(b"garbage" * 10)
    again = _run(_KERNEL, tmp_path)
    assert again.returncode == 0, again.stderr
    assert again.stdout.split() == [value, folder]  # the same answer, from the same (healed) cache
    from kinretarget.jit import _intact

    assert _intact(index[0].read_bytes(), 2)  # written again, whole


def test_a_kernel_cache_others_can_write_is_not_loaded(tmp_path: Path) -> None:
    from kinretarget.jit import private_folder

    first = _run(_KERNEL, tmp_path)
    folder = Path(first.stdout.split()[1])
    assert private_folder(folder)
    assert folder.stat().st_mode & 0o077 == 0  # created for its owner only
    folder.chmod(0o777)  # now anyone could plant a pickle there
    assert not private_folder(folder)
    run = _run(_KERNEL, tmp_path)
    assert run.returncode == 0, run.stderr
    assert Path(run.stdout.split()[1]) != folder  # compiled into a folder of the process instead


def test_the_serial_and_the_parallel_kernels_have_their_own_cache_files() -> None:
    # numba keys its cache files by the function's qualified name, not by its parallel flag: twins named
    # alike would share one entry, and a process would load the serial build for batches (one core)
    from kinretarget.ik import batch, refine_kernels

    for serial, parallel in (
        (batch._solve_serial, batch._solve_parallel),
        (refine_kernels._refine_serial, refine_kernels._refine_parallel),
    ):
        s, p = getattr(serial, "py_func", serial), getattr(parallel, "py_func", parallel)
        assert s.__qualname__ != p.__qualname__ and s.__code__ is p.__code__


def test_the_method_is_chosen_once_when_the_arm_is_built(robots: dict[str, kr.Robot]) -> None:
    from kinretarget.ik.fast import solve_single
    from kinretarget.ik.methods import CLOSED_FORM, REFINED

    for robot in robots.values():
        for arm in robot.arms.values():
            assert arm.method is (CLOSED_FORM if arm.spherical else REFINED)
            assert arm.constants is arm.geometry.packed  # one packed chain array, built once
    # the fast path answers one target like Arm.solve: in one compiled call, or through the batch path
    for name in ("hoap", "talos"):
        arm = robots[name].arms["left"]
        q = random_arm_q(arm, 1, seed=3)[0]
        p, _ = arm.forward(q)
        for swivel, previous in ((0.4, None), (0.4, q + 0.05), (None, q + 0.05)):
            one = solve_single(arm, p, swivel, previous)
            sol = arm.solve(p, swivel=swivel, previous=previous)
            np.testing.assert_array_equal(one.q, sol.q)
            assert one.status == int(sol.status) and one.swivel == float(sol.swivel)
