"""``scanner``: the simulated structured-light scanner of a scenario, on sim time.

Publishes ``/scanner/points`` (sensor_msgs/PointCloud2, frame ``scanner``: x y z float32 (m)
and intensity float32; stamp = exposure mid-time) and ``/scanner/info`` (std_msgs/String,
JSON ``{"scan_id", "stamp_ns", "exposure_ns", "viewpoint", "station"}``, one per scan), plus
the scanner's ``/sim/truth/...`` events.

Each event of ``Cell(scenario, seed).events(instrument='scanner')`` is published when
``/clock`` passes its stamp.  Parameters (config/params/scanner.yaml):

* ``scenario`` (str, ``'rlshs-field'``), ``seed`` (int, 0), ``end_time`` (float, 0.0 s = the
  whole plan), ``depth`` (int, 1000), ``diagnostics_period`` (float, 1.0 s sim),
  ``use_sim_time`` (bool, true): as for every simulated instrument.
* ``decimate`` (int, 1): publish every ``decimate``-th point of each cloud (golden bags).
* ``max_points`` (int, 0): at most this many points per cloud after decimation; 0 = all.
"""
from __future__ import annotations

from lsmetro_ros.nodes import _common as C


def decimate_cloud(points, *, decimate: int = 1, max_points: int = 0):
    """Every ``decimate``-th row of a structured cloud (N,), at most ``max_points`` rows."""
    step = max(1, int(decimate))
    out = points[::step]
    if max_points > 0 and out.shape[0] > max_points:
        out = out[:: -(-out.shape[0] // int(max_points))]
    return out


class ScannerNode(C.SimInstrumentNode):
    """Publishes the scanner events of the cell (clouds optionally decimated)."""

    instrument = 'scanner'
    extra_params = {'decimate': 1, 'max_points': 0}

    def __init__(self, *, cell=None, **kwargs):
        super().__init__('scanner', cell=cell, **kwargs)
        if self.params['decimate'] < 1 or self.params['max_points'] < 0:
            raise ValueError(f'scanner: decimate must be >= 1 and max_points >= 0, got '
                             f'{self.params["decimate"]}, {self.params["max_points"]}')

    def transform(self, topic: str, payload):
        if topic != '/scanner/points' or (self.params['decimate'] == 1
                                          and self.params['max_points'] == 0):
            return payload
        return {**payload, 'points': decimate_cloud(payload['points'],
                                                    decimate=self.params['decimate'],
                                                    max_points=self.params['max_points'])}


def main(args=None) -> None:
    C.run_node(ScannerNode, args)


if __name__ == '__main__':
    main()
