"""The 3-D views (`Outputs.markers`) and their MarkerArray form: geometry that follows the
state, frames at the marker rate, stable namespaces and ids."""

import numpy as np
import pytest
from visualization_msgs.msg import Marker

from ucm_dynamics import plants, scenarios
from ucm_msgs_py import markers


def test_lattice_spheres_sit_at_rest_position_plus_displacement():
    sc = scenarios.load('ex1_homogeneous')
    u = np.zeros(sc.q0.size)
    u[sc.actuated] = [10.0, -20.0]
    shapes = {s.name: s for s in sc.spec.outputs.markers(sc, 0.0, sc.q0, sc.v0, u)}
    x = shapes['masses'].points[:, 0]
    assert np.allclose(x - 2.0 * np.arange(1, 102), sc.q0)
    assert np.allclose(shapes['control_force'].vectors[:, 0], 0.05 * np.array([10.0, -20.0]))
    array = markers.marker_array(list(shapes.values()), 123)
    spheres = array.markers[0]
    assert spheres.type == Marker.SPHERE_LIST and len(spheres.points) == 101
    assert spheres.header.frame_id == 'world' and spheres.header.stamp.nanosec == 123


def test_beam_centreline_is_the_nodes_and_the_root_frame_is_the_identity():
    sc = scenarios.load('beam_8_verlet')
    shapes = {
        s.name: s for s in sc.spec.outputs.markers(sc, 0.0, sc.q0, sc.v0, np.zeros(sc.q0.size))
    }
    line = shapes['centreline'].points
    assert np.allclose(line[:, 0], np.linspace(0.0, 0.35, 9)) and np.allclose(line[:, 1:], 0)
    # undeformed: every cross-section frame (r_x, r_y, r_z) is the identity
    assert np.allclose(shapes['sections'].vectors, np.eye(3))
    array = markers.marker_array(list(shapes.values()), 0)
    assert [m.type for m in array.markers][:1] == [Marker.LINE_STRIP]
    ids = [(m.ns, m.id) for m in array.markers]
    assert len(ids) == len(set(ids))  # a viewer replaces, never accumulates


def test_beam_tracking_draws_the_tip_target_and_other_laws_none():
    # Ex. 4 (beam spec §12): the tip's target is (L, R (1 - e^(-40 t)) sin(200 t), .. cos)
    sc = scenarios.load('beam_ctrl_ex4_circle_smooth')
    t, zero = 0.01, np.zeros(sc.q0.size)
    shapes = {s.name: s for s in sc.spec.outputs.markers(sc, t, sc.q0, sc.v0, zero)}
    radius = 0.05 * (1.0 - np.exp(-40.0 * t))
    expected = [0.35, radius * np.sin(200.0 * t), radius * np.cos(200.0 * t)]
    assert np.allclose(shapes['target'].points, [expected], rtol=0, atol=1e-12)
    for name in ('beam_8_verlet', 'beam_clamp_written'):  # uncontrolled; a written objective
        other = scenarios.load(name)
        drawn = other.spec.outputs.markers(other, t, other.q0, other.v0, zero)
        assert 'target' not in {s.name for s in drawn}


@pytest.mark.parametrize(('t', 'rate', 'frame'), [(0.0, 30, 0), (1 / 30, 30, 1), (0.5, 0, None)])
def test_marker_frames(t, rate, frame):
    assert plants.marker_frame(t, rate) == frame
