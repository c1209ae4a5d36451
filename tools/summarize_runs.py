"""One line of figures for a set of finished runs (the seed counts in docs/benchmarks.md).

    .venv/bin/python tools/summarize_runs.py LABEL runs/chair-seed*

Prints: runs in which every skeleton stands, iterations and evaluations (median and
maximum), and over every standing skeleton of the last iterations the highest centre of
mass and foot lift (a standing skeleton has Psi = 0, so it kept within the no-throw and
no-hop limits; these say by how much).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def main() -> None:
    label, dirs = sys.argv[1], [Path(d) for d in sys.argv[2:]]
    results = [json.loads((d / "result.json").read_text()) for d in dirs if (d / "result.json").is_file()]
    if not results:
        sys.exit(f"{label}: no result.json under the given directories")
    success = [r for r in results if r["success"]]
    iterations = np.array([r["iterations"] for r in success]) if success else np.array([0])
    evaluations = np.array([r["evaluations"] for r in success]) if success else np.array([0])
    standing = [s for r in results for s in r["history"][-1]["skeletons"] if s["standing"]]
    peak_com = max((s["peak_com_height_m"] for s in standing), default=float("nan"))
    peak_lift = max((s["peak_foot_lift_m"] for s in standing), default=float("nan"))
    print(
        f"{label}: {len(success)}/{len(results)} runs stand all; iterations median {np.median(iterations):g} "
        f"max {iterations.max()}; evaluations median {np.median(evaluations):g} max {evaluations.max()}; "
        f"standing skeletons: peak CoM <= {peak_com:.3f} m, foot lift <= {1000 * peak_lift:.0f} mm"
    )


if __name__ == "__main__":
    main()
