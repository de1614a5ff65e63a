"""Hostile inputs to every file palm reads, through the command line; counts of what came out.

Four kinds of input, each a shipped or freshly written file mutated at random (keys deleted,
values replaced by JSON of other types, NaN and huge numbers, strings edited character by
character, bytes flipped, text cut short, files renamed or swapped for a FIFO):

- ``hierarchy``: ``hierarchies/taxi-expert.json`` -> ``palm validate``;
- ``experiment``: a small Taxi experiment -> ``palm validate``, then ``palm run``;
- ``model``: a trial's saved models, one file mutated -> ``palm run --load-models``;
- ``run-folder``: a small run's folder (experiment.json, inputs.json, episodes.csv) ->
  ``palm summary``, ``palm run --resume``, and now and then ``palm plot``.

Each command runs in this process with a 20 s alarm.  An outcome is *accepted* (exit 0), a
*clean error* (exit 1 or 2 with ``error:`` lines and no traceback), a *traceback* (any
exception out of ``palm``, or a validator's "internal error"), or a *hang* (the alarm).
The property is: no tracebacks, no hangs.  ``python tests/input_fuzz.py --inputs N`` prints
the counts (tests/test_input_fuzz.py runs a few of each kind).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import os
import random
import shutil
import signal
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("PALM_REPORT", "0")

from palm_framework.cli import main

ROOT = Path(__file__).resolve().parent.parent
KINDS = ("hierarchy", "experiment", "model", "run-folder")
HANG_SECONDS = 20
#: Work any fuzzed run may do: larger runs are refused by the limit, as they should be.
LIMITS = ["--max-episodes", "60", "--max-states", "200000"]

NAMES = ["root", "get", "put", "navigate", "north", "taxi", "passenger", "depot", "p", "d",
         "x", "y", "palm-et", "taxi-expert", "rmax", "value_iteration", "", "..", "../x",
         "__class__", "\u00e9", "NaN"]  # fmt: skip
SCALARS: list[Any] = [None, True, False, 0, 1, -1, 2, 5, 10**9, 10**30, 0.5, -0.0, 1e308,
                      float("nan"), float("inf"), -float("inf"), "", "x", "taxi.x / 0",
                      "passenger_at_goal(None)", "\uff54axi.x == 1", [], {}]  # fmt: skip
CHARS = "abcxyz_019 .,:()[]{}'\"=<>!+-*/%\n\t\x00\u00e9\ufeff"


class Hang(BaseException):
    """The alarm went off: the command did not return in HANG_SECONDS."""


@dataclass
class Counts:
    inputs: int = 0
    accepted: int = 0
    clean_errors: int = 0
    tracebacks: int = 0
    hangs: int = 0
    examples: list[str] = field(default_factory=list)

    def row(self, kind: str) -> str:
        return (
            f"{kind:<12} {self.inputs:>7} {self.accepted:>9} {self.clean_errors:>13} "
            f"{self.tracebacks:>11} {self.hangs:>6}"
        )


def run_palm(argv: list[str]) -> tuple[str, str]:
    """(outcome, detail) of ``palm ARGV`` in this process."""

    def alarm(signum: int, frame: Any) -> None:
        raise Hang

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(HANG_SECONDS)
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv)
    except Hang:
        return "hang", " ".join(argv)
    except SystemExit as done:  # argparse
        code = done.code if isinstance(done.code, int) else 2
    except BaseException as error:
        return "traceback", f"{type(error).__name__}: {error} <- {' '.join(argv)}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    text = err.getvalue()
    if "Traceback" in text or "internal error" in text:
        return "traceback", text[-500:]
    if code == 0:
        return "accepted", ""
    if code in (1, 2) and "error:" in text:
        return "clean", ""
    return "traceback", f"exit {code} without a message: {text[-300:]}"


# ----------------------------------------------------------------------------- mutations


def places(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = []
    if isinstance(node, dict):
        for key, value in node.items():
            out += [(*path, key), *places(value, (*path, key))]
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out += [(*path, i), *places(value, (*path, i))]
    return out


def random_json(rng: random.Random, depth: int = 0) -> Any:
    roll = rng.random()
    if depth > 2 or roll < 0.6:
        return rng.choice([*SCALARS, *NAMES])
    if roll < 0.8:
        return [random_json(rng, depth + 1) for _ in range(rng.randrange(3))]
    return {rng.choice(NAMES): random_json(rng, depth + 1) for _ in range(rng.randrange(3))}


def edit_text(rng: random.Random, text: str) -> str:
    for _ in range(rng.randint(1, 3)):
        at = rng.randrange(len(text) + 1)
        char = rng.choice(CHARS)
        kind = rng.choice(["insert", "delete", "replace"])
        if kind == "insert" or not text:
            text = text[:at] + char + text[at:]
        elif kind == "delete":
            text = text[:at] + text[at + 1 :]
        else:
            text = text[:at] + char + text[at + 1 :]
    return text


def mutate_json(rng: random.Random, data: Any) -> Any:
    data = copy.deepcopy(data)
    for _ in range(rng.choice([1, 1, 1, 2, 3])):  # mostly one change: inputs that get far
        found = places(data)
        if not found:
            break
        path = rng.choice(found)
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        key, value = path[-1], parent[path[-1]]
        op = rng.choice(["delete", "replace", "edit", "rename", "number"])
        if op == "delete":
            del parent[key]
        elif op == "edit" and isinstance(value, str):
            parent[key] = edit_text(rng, value)
        elif op == "rename" and isinstance(parent, dict):
            parent[rng.choice(NAMES)] = parent.pop(key)
        elif op == "number" and isinstance(value, int | float) and not isinstance(value, bool):
            parent[key] = rng.choice([0, -1, value + 1, value * 1000, 10**12, 1e300, -value])
        else:
            parent[key] = random_json(rng)
    return data


def mutate_bytes(rng: random.Random, raw: bytes) -> bytes:
    kind = rng.choice(["truncate", "garbage", "flip"])
    if kind == "truncate":
        return raw[: rng.randrange(len(raw) + 1)]
    if kind == "garbage":
        at = rng.randrange(len(raw) + 1)
        return raw[:at] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 8))) + raw[at:]
    out = bytearray(raw)
    for _ in range(rng.randint(1, 4)):
        out[rng.randrange(len(out))] = rng.randrange(256)
    return bytes(out)


def dumps(data: Any) -> str:
    return json.dumps(data, indent=1)  # NaN and Infinity come out as such: they are inputs too


def mutated_file(rng: random.Random, path: Path, data: Any) -> None:
    """Write ``data`` mutated at the JSON level, or its text mutated at the byte level."""
    if rng.random() < 0.75:
        path.write_text(dumps(mutate_json(rng, data)), encoding="utf-8")
    else:
        path.write_bytes(mutate_bytes(rng, dumps(data).encode("utf-8")))


# ----------------------------------------------------------------------------- the inputs


def small_experiment(hierarchy: str = "taxi-expert") -> dict[str, Any]:
    return {
        "name": "fuzz",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [
            {"label": "palm-et", "hierarchy": hierarchy},
            {"label": "q", "kind": "qlearning", "params": {"learning_rate": 0.5}, "trials": 1},
        ],
        "trials": 2,
        "episodes": 3,
        "seed": 1,
        "summary_episodes": 2,
    }


class Fuzzer:
    """Makes the inputs of each kind in a scratch folder and runs palm on them."""

    def __init__(self, scratch: Path, seed: int) -> None:
        self.scratch = scratch
        self.rng = random.Random(seed)
        self.expert = json.loads((ROOT / "hierarchies" / "taxi-expert.json").read_text())
        base = scratch / "base"
        quiet = ["--quiet", "--no-plot", "--jobs", "1"]
        experiment = base / "experiment-source.json"
        base.mkdir(parents=True)
        experiment.write_text(json.dumps(small_experiment()))
        with contextlib.redirect_stdout(io.StringIO()):
            code = main(["run", str(experiment), *quiet, "--out", str(base / "run"),
                         "--save-models", str(base / "models")])  # fmt: skip
        assert code == 0, "the base run failed"
        self.run_folder = base / "run"
        self.models = base / "models" / "palm-et" / "trial-0"
        self.count = 0

    def fresh(self) -> Path:
        self.count += 1
        folder = self.scratch / f"input-{self.count}"
        folder.mkdir()
        return folder

    def hierarchy(self) -> list[list[str]]:
        path = self.fresh() / "h.json"
        mutated_file(self.rng, path, self.expert)
        return [["validate", str(path)]]

    def experiment(self) -> list[list[str]]:
        folder = self.fresh()
        data = small_experiment()
        if self.rng.random() < 0.3:
            data["agents"][0]["pretrain"] = {"episodes": 2, "subtasks": ["navigate"]}
        if self.rng.random() < 0.3:
            data["agents"][0]["load_models"] = {"folder": str(self.models)}
        path = folder / "e.json"
        mutated_file(self.rng, path, data)
        out = folder / "out"
        return [["validate", str(path)],
                ["run", str(path), "--quiet", "--no-plot", "--jobs", "1", *LIMITS,
                 "--out", str(out)]]  # fmt: skip

    def model(self) -> list[list[str]]:
        folder = self.fresh() / "models"
        shutil.copytree(self.models, folder)
        files = sorted(folder.glob("*.model.json"))
        target = self.rng.choice(files)
        roll = self.rng.random()
        if roll < 0.05:
            target.unlink()
            os.mkfifo(target)
        elif roll < 0.1:
            target.rename(folder / f"{self.rng.choice(NAMES)}.model.json")
        else:
            mutated_file(self.rng, target, json.loads(target.read_text()))
        return [["run", "taxi-small", "--agents", "palm-et", "--trials", "1", "--episodes", "2",
                 "--quiet", "--no-plot", "--jobs", "1", *LIMITS, "--out",
                 str(folder.parent / "out"), "--load-models", str(folder)]]  # fmt: skip

    def run_folder_(self) -> list[list[str]]:
        folder = self.fresh() / "run"
        shutil.copytree(self.run_folder, folder, ignore=shutil.ignore_patterns(".palm-lock"))
        name = self.rng.choice(["episodes.csv", "episodes.csv", "experiment.json", "inputs.json"])
        target = folder / name
        if name == "episodes.csv":
            raw = target.read_bytes()
            if self.rng.random() < 0.5:
                target.write_bytes(mutate_bytes(self.rng, raw))
            else:
                lines = raw.decode().splitlines()
                i = self.rng.randrange(len(lines))
                cells = lines[i].split(",")
                cells[self.rng.randrange(len(cells))] = str(self.rng.choice([*SCALARS, *NAMES]))
                lines[i] = ",".join(cells)
                target.write_text("\n".join(lines) + "\n")
        else:
            mutated_file(self.rng, target, json.loads(target.read_text()))
        commands = [["summary", str(folder)],
                    ["run", "--resume", str(folder), "--quiet", "--no-plot", *LIMITS]]  # fmt: skip
        if self.rng.random() < 0.1:
            commands.append(["plot", str(folder), "--out", str(folder.parent / "p.png")])
        return commands

    def inputs(self, kind: str) -> list[list[str]]:
        return {
            "hierarchy": self.hierarchy,
            "experiment": self.experiment,
            "model": self.model,
            "run-folder": self.run_folder_,
        }[kind]()


def fuzz(inputs: int, seed: int = 0, kinds: tuple[str, ...] = KINDS) -> dict[str, Counts]:
    """Try ``inputs`` inputs of each kind; the counts per kind."""
    found = {kind: Counts() for kind in kinds}
    with tempfile.TemporaryDirectory(prefix="palm-fuzz-") as scratch:
        fuzzer = Fuzzer(Path(scratch), seed)
        for kind in kinds:
            counts = found[kind]
            for _ in range(inputs):
                counts.inputs += 1
                outcomes = [run_palm(argv) for argv in fuzzer.inputs(kind)]
                kinds_seen = [o for o, _ in outcomes]
                if "hang" in kinds_seen:
                    counts.hangs += 1
                elif "traceback" in kinds_seen:
                    counts.tracebacks += 1
                elif "clean" in kinds_seen:
                    counts.clean_errors += 1
                else:
                    counts.accepted += 1
                counts.examples += [d for o, d in outcomes if o in ("hang", "traceback")][:3]
    return found


def report(found: dict[str, Counts]) -> str:
    lines = [f"{'kind':<12} {'inputs':>7} {'accepted':>9} {'clean errors':>13} "
             f"{'tracebacks':>11} {'hangs':>6}"]  # fmt: skip
    lines += [counts.row(kind) for kind, counts in found.items()]
    for kind, counts in found.items():
        lines += [f"{kind}: {example}" for example in counts.examples[:5]]
    return "\n".join(lines)


def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--inputs", type=int, default=200, help="inputs of each kind")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kinds", default=",".join(KINDS))
    args = parser.parse_args(argv)
    found = fuzz(args.inputs, args.seed, tuple(args.kinds.split(",")))
    print(report(found))
    return 0 if all(c.tracebacks == 0 and c.hangs == 0 for c in found.values()) else 1


if __name__ == "__main__":
    sys.exit(_main())
