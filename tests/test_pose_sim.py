"""A PoseDMP motion executed on the simulated iiwa through the full-pose IK (tpdmp.sim.pose)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("pybullet_data")

from tpdmp import TPDMP  # noqa: E402
from tpdmp.core import _quaternion as qt  # noqa: E402
from tpdmp.datasets.families import get_pose_family  # noqa: E402
from tpdmp.estimators.pose import PoseDMP  # noqa: E402
from tpdmp.sim.pose import run_pose_path  # noqa: E402


@pytest.fixture(scope="module")
def model():
    f = get_pose_family("pour1")
    return PoseDMP(TPDMP()).fit(f.demos, f.task, f.times, goal_as_task_param=True)


@pytest.mark.parametrize("T", [0.5, 0.7])  # inside the demos and 0.33 spreads outside
def test_a_generated_pour_runs_on_the_iiwa_with_full_pose(model, T):
    t, P = model.generate([T])
    run = run_pose_path(P, float(t[1] - t[0]))  # strict: raises at an unreachable sample
    # ik_path's acceptance (1 mm, 10 mrad) held at every sample; solved much closer
    assert run.ik.max_pos_error < 1e-3 and run.ik.max_rot_error < 1e-2
    # the servo tracks its joints within a few mrad (Execution.max_tracking_error); through the
    # arm's reach (< 1.3 m) that is a few mm and a few tens of mrad at most
    assert run.execution.max_tracking_error < 0.02
    assert run.pos_error.max() < 5e-3 and run.rot_error.max() < 0.02
    # at rest after the motion the flange holds the learned goal pose
    goal = model.predict_goal([T])
    end = run.execution.t > t[-1] + 0.2
    assert run.pos_error[end].max() < 1e-3
    # (the IK stops below rot_tol = 1 mrad; at rest the servo adds next to nothing)
    assert qt.angle(run.execution.body_quat["lbr_iiwa_link_7"][end], goal[3:]).max() < 2e-3


def test_run_pose_path_checks_its_input():
    with pytest.raises(ValueError, match="poses"):
        run_pose_path(np.zeros((10, 6)), 0.01)
    with pytest.raises(ValueError, match="unit quaternions"):
        run_pose_path(np.zeros((10, 7)), 0.01)
