"""`prop` with two classical completion settings on the same SGBM centres: today's defaults against the
settings of the native training cache (docs/prepared_cache_config.json, the prior RGBD-SHG-SIDENet 0.2.0
was trained with). A diagnostic for docs/models.md ("Ablations"): the settings are chosen on synth-val only;
Motorcycle is reported, never used to choose.

    python scripts/prior_settings_check.py synth-val 24
    python scripts/prior_settings_check.py motorcycle 1
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from app.dataclass_io import config_from_dict
from app.evaluation.metrics import MetricAccumulator
from app.evaluation.runner import iter_dataset
from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.completion import CompletionConfig, complete_surround

OLD = Path(__file__).resolve().parents[1] / "docs" / "prepared_cache_config.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", help="synth-val, synth-test or motorcycle")
    ap.add_argument("n", type=int)
    args = ap.parse_args()
    settings = {"today": CompletionConfig(),
                "native cache": config_from_dict(CompletionConfig, json.loads(OLD.read_text())["completion"])}
    accs = {k: MetricAccumulator() for k in settings}
    for s in iter_dataset(args.dataset, args.n, None):
        disp, conf = classical_stereo(s.wide, s.tele, s.rig, SgbmConfig())
        inside = s.rig.tele_mask()
        centre = np.where(inside, disp, np.nan).astype(np.float32)
        for name, cfg in settings.items():
            filled, _ = complete_surround(s.wide, centre, np.where(inside, conf, 0).astype(np.float32), s.rig, cfg)
            accs[name].add(np.where(np.isfinite(centre), centre, filled), s.disparity, s.rig)  # = the prop mode
    for name, acc in accs.items():
        r = acc.result()
        print(f"{args.dataset}: prop with the {name} settings: D1-all {r['d1_all']:.2f} %, EPE {r['epe_all']:.2f} px")


if __name__ == "__main__":
    main()
