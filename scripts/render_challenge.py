"""Re-derive the challenge verdicts, table and figure of a `gridhvac compare --challenge` run
from its compare.json (no simulation): after a change of the targets or of the table's format.

    python scripts/render_challenge.py runs/challenge        # rewrites challenge.{txt,md}, the
                                                             # 'challenge' block, figures/challenge.png
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from gridhvac_env.baselines.challenge import challenge_markdown, format_challenge, verdicts
    from gridhvac_env.baselines.figures import save_challenge_figure
    from gridhvac_env.evaluation.outputs import json_text
    from gridhvac_env.leaderboard.tracks import track_of

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    run = Path(args[0])
    result = json.loads((run / "compare.json").read_text())
    if not result.get("config", {}).get("challenge"):
        print(f"{run}/compare.json is not a --challenge run", file=sys.stderr)
        return 2
    agents = result["config"]["agents"]
    scenarios = result.get("config", {}).get("scenarios")
    extra = {"scenarios": tuple(scenarios)} if scenarios else {}   # an IEEE 123 run names its pair
    result["challenge"] = verdicts(result["paired"], agents, {a: track_of(a) for a in agents},
                                   per_cell=result.get("per_cell"), **extra)
    text = format_challenge(result)
    (run / "compare.json").write_text(json_text(result, indent=1))
    (run / "challenge.txt").write_text(text.lstrip("\n") + "\n")
    (run / "challenge.md").write_text(challenge_markdown(result))
    save_challenge_figure(result, run / "figures")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
