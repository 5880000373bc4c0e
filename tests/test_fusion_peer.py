"""The benchmark's numpy + cKDTree peer implements the same map as the core (so the speed
comparison in benchmarks/ is between equal results)."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from peer_ckdtree import CKDTreePointMap  # noqa: E402

from navfusion import PointMap  # noqa: E402
from navfusion.synthetic import IndoorStream, StreamConfig  # noqa: E402


def test_peer_equals_core_on_a_stream():
    stream = IndoorStream(StreamConfig(frames=60, points_per_frame=256, num_classes=6,
                                       room_size_m=(5.0, 4.0, 2.6), num_furniture=4, seed=3))
    core, peer = PointMap(6), CKDTreePointMap(6, rebuild_every=500)
    for t, f in enumerate(stream):
        s = core.integrate(f.points, f.probs)
        assert (s.inserted, s.fused) == peer.integrate(f.points, f.probs)
        if t % 20 == 19:
            np.testing.assert_allclose(core.consistency, peer.consistency, atol=1e-3)
    assert len(core) == len(peer) > 1000
    np.testing.assert_array_equal(core.positions, peer.pos[: len(peer)])
    np.testing.assert_array_equal(core.links, peer.links[: len(peer)])
    np.testing.assert_allclose(core.probs, peer.probs[: len(peer)], atol=1e-5)
