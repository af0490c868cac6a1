"""Write ``stator_synthetic.csv``: a SYNTHETIC station acceleration record (not a measurement).

The layout is that of SAMS/PIMS acceleration exports (``Time (s), X-Axis (ug), …``), the
format ``aris-design validate --stator FILE`` reads (:mod:`aris_ctrl.design.stator_record`).
The content is :func:`aris_ctrl.design.requirements.iss_like_stator_acceleration`: band RMS
10 × the ISS vibratory requirement from 0.1 Hz up (falling as f² below), random phases with
a fixed seed, 12 s at 200 samples/s, in µg.  Nothing is fetched: run
``python designs/examples/make_stator_synthetic.py`` to regenerate the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aris_ctrl.conventions import MICRO_G
from aris_ctrl.design.requirements import iss_like_stator_acceleration

RATE_HZ = 200.0
DURATION_S = 12.0
FACTOR = 10.0
SEED = 17


def main(path=None) -> Path:
    path = Path(__file__).with_name("stator_synthetic.csv") if path is None else Path(path)
    t = np.arange(int(DURATION_S * RATE_HZ) + 1) / RATE_HZ
    a_ug = iss_like_stator_acceleration(t, factor=FACTOR, seed=SEED)[:, :3] / MICRO_G
    lines = [
        "# SYNTHETIC station acceleration record -- NOT A MEASUREMENT.",
        "# Made by designs/examples/make_stator_synthetic.py with aris_ctrl's",
        f"# iss_like_stator_acceleration(factor={FACTOR:g}, seed={SEED}): band RMS "
        f"{FACTOR:g} x the ISS requirement from 0.1 Hz.",
        f"# Layout of a SAMS/PIMS export; sample rate {RATE_HZ:g} sps; axes: station (S) frame.",
        "Time (s), X-Axis (ug), Y-Axis (ug), Z-Axis (ug)",
    ]
    lines += [f"{ti:.3f}, {x:.6g}, {y:.6g}, {z:.6g}" for ti, (x, y, z) in zip(t, a_ug,
                                                                            strict=True)]
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


if __name__ == "__main__":
    print(f"wrote {main()}")
