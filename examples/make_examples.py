"""Write the example data sets shipped in ``examples/``.

- ``transport_demos.csv``: 6 kinesthetic demonstrations of the collaborative transport,
  recorded in the physical task-space world (``compliant.sim.transport.record_demonstrations(
  TransportScene(), 6, random_state=0)``: a teacher guides the robot's hand while the simulated
  partner carries a 4 kg object with it; the demonstrations of ``compliant reproduce transport
  --quick --seed 0``): [t, x, ẋ, f] of the robot's hand every 20 ms for 10 s (501 samples
  each), with the object's initial and placed poses as the two frames; one row per sample,
  numbers to 9 significant digits (about 1e-9 relative: far below the data's own
  variability, and enough for the rotations to pass the 1e-6 orthonormality check).
  Positions are in the transport world's frame, which is that of the arm scene of ``compliant
  simulate`` for a TP-GMM skill.
- ``transport_demos.npz``: the same demonstrations, exact, via ``DemoSet.save``.
- ``point_to_point.csv``: 6 synthetic 3-D point-to-point demonstrations of 100 steps (3 s)
  from the report's x(0) = [−0.56, −0.42, 0.22] m (± 4 cm) to g = [−0.6, 0.18, 0.25] m
  (``compliant.data.synthetic.point_to_point_3d(n_steps=100, random_state=0)``, Fig. 5), in
  the LWR4+'s base frame: the worked example of ``compliant fit seds`` and ``simulate``.

Run from anywhere: ``python examples/make_examples.py [--out DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from compliant.data import read_csv, write_csv
from compliant.data.synthetic import point_to_point_3d
from compliant.sim.transport import TransportScene, record_demonstrations

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="output folder (default: here)")
    out = parser.parse_args(argv).out
    out.mkdir(parents=True, exist_ok=True)
    demos, _ = record_demonstrations(TransportScene(), n_demos=6, random_state=0)
    csv_path = write_csv(demos, out / "transport_demos.csv", float_format="%.9g")
    npz_path = demos.save(out / "transport_demos.npz")
    # Reading back proves the CSV is valid at this precision.
    assert len(read_csv(csv_path)) == len(demos)
    reach = point_to_point_3d(n_demos=6, n_steps=100, random_state=0)
    p2p_path = write_csv(reach, out / "point_to_point.csv", float_format="%.9g")
    assert len(read_csv(p2p_path)) == len(reach)
    for path in (csv_path, npz_path, p2p_path):
        print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
