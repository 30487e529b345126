"""The golden near-field recording (tests/data/golden/lunge-recommended.mcap) and how it is made.

    python -m tests.runtime.golden --write          # regenerate the committed file
    python -m tests.runtime.golden --out RUN.mcap   # make the same run elsewhere (to compare with it)

The run: `lunge`, seed 1, the recommended estimator (robust EKF + the shipped Geo-LSTM), 7 s of loop time,
no display topics (`scene_period_ns = 0`), the lunge in the first robot cycle (`approach__cycle = 0`, as
in the scenario baselines). Made with run-spec version 8 (`robot_limit_fraction` recorded, 1 for the
simulated Panda; its 22400 messages are identical to the version-7 golden's, which was the version-6
golden's run with the `z_d_along` option recorded), Z_d on the largest axis with the shipped calibration (the recommended estimator's factor 1.4 and
15.7 mm floor).
1.7 MB, under the 2 MB the repository allows for it.

tests/runtime/test_golden.py replays the stored file and requires every output to match (deterministic
stages exactly, downstream of the Geo-LSTM within its stated 1e-5), and checks that a run made today has
the golden's spec and inputs. Regenerating is legitimate only for a deliberate behaviour change (an
estimator, the monitor, a parameter default, the simulator or a model changed on purpose): name the change
in the commit message, with what it did to the run (`hrc-localizer replay OLD.mcap --check` against today's
code shows which outputs moved). A golden file rewritten to make a failing test pass hides the regression
it exists to catch.
"""
from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

from hrc_localizer.runtime.params import RuntimeParams
from hrc_localizer.runtime.session import RunOptions, run

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden" / "lunge-recommended.mcap"
MAX_BYTES = 2_000_000  # what the repository allows a committed recording
SCENARIO, SEED, DURATION_S = "lunge", 1, 7.0
OVERRIDES = {"approach__cycle": 0}
# the spec's entries that depend on where and how the run was started, not on what it computed
CHECKOUT_DEPENDENT = ("command",)
MODEL_LOCATION = ("model_path", "description")  # the model's absolute path (the sha256 names the model)


def make(out: str | Path) -> Path:
    """Run the golden case into the recording `out`; returns its path."""
    run(RunOptions(scenario=SCENARIO, seed=SEED, duration_s=DURATION_S, out=str(out), plot=False,
                   overrides=dict(OVERRIDES), params=RuntimeParams(scene_period_ns=0)),
        note=lambda *_: None)
    return Path(out)


def portable_spec(metadata: dict) -> dict:
    """A recording's run spec and cell without what depends on the checkout that made it."""
    spec = json.loads(metadata["run_spec"]["json"])
    for key in CHECKOUT_DEPENDENT:
        spec.pop(key)
    for key in MODEL_LOCATION:
        spec["estimator"].pop(key)
    return {"run_spec": spec, "cell": metadata["cell"]["toml"]}


def write() -> int:
    """Make the golden recording, check it (size, replay), and put it in place."""
    from hrc_localizer.runtime.replay import replay
    with tempfile.TemporaryDirectory() as d:
        made = make(Path(d) / GOLDEN.name)
        size = made.stat().st_size
        if size > MAX_BYTES:
            print(f"the golden recording has {size} bytes, more than the {MAX_BYTES} allowed: not written")
            return 1
        result = replay(made)
        if not result.ok:
            print(result.report() + "\nthe fresh recording does not replay: not written")
            return 1
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(made, GOLDEN)
    print(f"wrote {GOLDEN} ({size} bytes; {result.ticks['monitor']} monitor ticks, replay check PASS)")
    return 0


def main(argv: list[str]) -> int:
    if argv == ["--write"]:
        return write()
    if len(argv) == 2 and argv[0] == "--out":
        print(make(argv[1]))
        return 0
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
