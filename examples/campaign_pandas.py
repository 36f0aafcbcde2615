"""Run a small campaign from Python and load its results with pandas.

Every (controller, behaviour, predictor, seed) is one closed-loop run of the scenario; the
campaign writes ``results.csv`` (one row per run), ``summary.md`` and one folder per run with its
``ticks.csv`` (one row per 4 ms tick, columns = :class:`safe_traj.sim.records.TickRecord`'s fields).

    python examples/campaign_pandas.py [--duration S] [--seeds N] [--workers K] [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from safe_traj import load_campaign, make_specs, run_campaign


def main(duration: float = 6.0, seeds: int = 1, workers: int = 1, out: Path = Path("campaign-example"),
         controllers: tuple[str, ...] = ("qp", "scaling", "qp+shield")) -> pd.DataFrame:
    scenario_toml, camp = load_campaign("experiments/campaign.toml" if Path("experiments/campaign.toml").is_file()
                                        else "default")
    camp = {**camp, "controllers": list(controllers), "behaviours": ["scripted:reach"], "duration_s": duration}
    out.mkdir(parents=True, exist_ok=True)
    specs = make_specs(scenario_toml, "campaign example", camp, seeds, out)
    run_campaign(specs, workers, out, progress=False)
    results = pd.read_csv(out / "results.csv")
    print(results[["controller", "behaviour", "seed", "pieces_placed", "contacts", "violations",
                   "stopped_fraction", "min_true_distance_m"]].to_string(index=False))
    ticks = pd.read_csv(Path(results["run_dir"].iloc[0]) / "ticks.csv")
    print(f"\n{results['run_dir'].iloc[0]}: {len(ticks)} ticks, TCP speed max {ticks['tcp_speed'].max():.2f} m/s, "
          f"closest true distance {ticks['min_true_distance'].min():.3f} m")
    return results


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("campaign-example"))
    a = ap.parse_args()
    main(a.duration, a.seeds, a.workers, a.out)
