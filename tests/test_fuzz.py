"""Fuzzing the config loader and the command line (issues 7 and 40): every malformed input ends
with exit 0 or 2 and a one-line message -- never a traceback, another exit code or a hang.

In-process (``cli.main`` with stderr captured), from a fixed seed: mutated copies of the shipped
configurations (some no longer UTF-8), every key given values of the wrong type or impossible
values, structural TOML oddities, random command lines of every subcommand and flag (``grasp
--reproduction``, ``sweep --devices/--sharding/--lanes``, ``improve --method``, ``evaluate --all``,
abbreviated and unknown flags, commands that do not exist), binary, empty and directory
"configurations", impossible output paths, random sweep directories for ``--resume``,
``improve`` and ``evaluate``, and a valid sweep directory another process holds locked. Sweeps
are only validated (``--print-config``) or refused, never run. The number of inputs tried is
printed (``pytest -s``) and checked against a floor.
"""
import contextlib
import io
import json
import pathlib
import signal

import numpy as np
import pytest





from graspjax import cli
from graspjax.io.config import SweepConfig, _TABLE_TYPES, config_to_dict, load_config
from graspjax.io.config_checks import ConfigError

CONFIGS = pathlib.Path(__file__).parents[1] / "configs"
SEED = 20240607
CASE_SECONDS = 20  # a case that takes longer counts as a hang

WRONG_VALUES = ['"text"', "''", "0", "-1", "1", "2.5", "-0.0", "1e-320", "1e308", "-1e308", "nan", "inf", "-inf",
                "true", "false", "[]", "[1, 2]", "[0.0, 0.0, 0.0]", "[[0, 0, 0, 0, 1, 0]]", '["a", "b", "c"]',
                "[[1, 2], [3]]", "{a = 1}", "1979-05-27", "07:32:00", "99999999999999999999999999", "-99999999999",
                "0x10", "1_000", '"\\u00e9\\u00e8"', '"' + "x" * 300 + '"', "[nan, 0.0, 0.0]", "[1e400, 0, 0]"]
STRUCTURAL = ["", "\n\n", "# only a comment\n", "x = 1\n", "[problem]\n[problem]\n", "[[problem]]\nlabel = 'a'\n",
              "problem = 3\n", "[problem.sub]\nx = 1\n", "problem.formulation = 'joint'\n", "[object]\ntype = 'torus'\n",
              "[]\n", "[ problem ]\nformulation = 'joint'\n", "\ufeff[problem]\n", "[problem]\nformulation =\n",
              "[problem]\nformulation = 'joint' 'x'\n", "[sweep]\nrestarts = 10000000000\n", "[solver]\ninner_iterations = 10000000\n",
              "[hand]\nsynergies = '/nonexistent.csv'\n[problem]\nformulation = 'synergy'\n", "\x00\x01\x02",
              "[object]\nradius = 5.0\n", "[object]\nradius = 0.02\ntype = 'sphere'\nsemi_axes = [0, 0, 0]\n",
              "[sweep]\nstandoff = [0.5, 0.6]\n", "[contact]\ngravity = [0, 0, 0]\n", "[task]\nforce_directions = [[0,0,0,0,0,0]]\n",
              "\udcff\udcfe[problem]\n", "[problem]\nlabel = '\udc81'\n",  # not UTF-8 (written with surrogatepass)
              "[object]\nposition = [5.0, 0.0, 0.0]\n", "[object]\nposition = [0.0, 0.0, 150.0]\n"]
MUTATION_ALPHABET = list("[]{}=\"',.#-+_ \n\t0123456789eEnaitfruxyz") + ["\\", "\u00e9", "\x00", "inf", "nan", "1e999",
                                                                        "\udcff"]


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang


def run(argv):
    """(exit code, stdout, stderr) of cli.main(argv) in-process; argparse's SystemExit included."""
    out, err = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_SECONDS)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli.main(argv)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except Hang:
        pytest.fail(f"no answer within {CASE_SECONDS} s: {argv}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, out.getvalue(), err.getvalue()


def check_outcome(argv, code, out, err):
    where = f"{argv!r}\nstderr: {err[-2000:]}"
    assert "Traceback" not in err and "Traceback" not in out, where
    assert code in (0, 2), where
    if code == 2:
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        assert lines and lines[-1].startswith("graspjax: error: ") and len(lines[-1]) > len("graspjax: error: ") + 3, where


def _mutate(text: str, rng) -> str:
    chars = list(text)
    for _ in range(int(rng.integers(1, 5))):
        op = rng.integers(0, 5)
        i = int(rng.integers(0, max(len(chars), 1)))
        if op == 0 and chars:  # delete a slice
            del chars[i: i + int(rng.integers(1, 12))]
        elif op == 1:  # insert a token
            chars[i:i] = list(MUTATION_ALPHABET[int(rng.integers(len(MUTATION_ALPHABET)))])
        elif op == 2 and chars:  # replace a character
            chars[min(i, len(chars) - 1)] = MUTATION_ALPHABET[int(rng.integers(len(MUTATION_ALPHABET)))]
        elif op == 3:  # truncate
            chars = chars[:i]
        else:  # duplicate a line
            lines = "".join(chars).splitlines(keepends=True)
            if lines:
                k = int(rng.integers(len(lines)))
                lines.insert(k, lines[k])
            chars = list("".join(lines))
    return "".join(chars)


def malformed_configs(rng):
    """(name, TOML text) cases."""
    shipped = sorted(CONFIGS.glob("*.toml"))
    texts = [p.read_text() for p in shipped]
    for k in range(160):
        yield f"mutation{k}", _mutate(texts[k % len(texts)], rng)
    keys = [(t, k) for t, cls in _TABLE_TYPES.items() for k in config_to_dict(SweepConfig())[t]]
    for table, key in keys:  # every key with 5 wrong or impossible values
        for v in rng.choice(WRONG_VALUES, size=5, replace=False):
            yield f"{table}.{key}={v}", f"[{table}]\n{key} = {v}\n"
    for k, text in enumerate(STRUCTURAL):
        yield f"structural{k}", text
    for k in range(20):  # unknown keys and tables
        name = "".join(rng.choice(list("abcdefghij_"), size=int(rng.integers(1, 9))))
        table = list(_TABLE_TYPES)[k % len(_TABLE_TYPES)]
        yield f"unknown{k}", f"[{table}]\n{name} = 1\n" if k % 2 else f"[{name}]\nx = 1\n"


def test_fuzz_config_loader_and_sweep_validation(tmp_path, capsys):
    rng = np.random.default_rng(SEED)
    path = tmp_path / "fuzz.toml"
    tried = rejected = 0
    for name, text in malformed_configs(rng):
        path.write_bytes(text.encode("utf-8", "surrogatepass"))
        try:
            cfg = load_config(path)
        except ConfigError as exc:  # the loader's only error, naming the file
            assert str(path) in str(exc), (name, str(exc))
            cfg = None
        argv = ["sweep", str(path), "--print-config"]
        code, out, err = run(argv)
        check_outcome(argv + [name], code, out, err)
        assert (code == 0) == (cfg is not None), (name, err)
        if code == 0:  # what --print-config prints loads back to the same configuration
            assert load_config_text(out, tmp_path) == cfg, name
        else:
            assert str(path) in err, (name, err)
            rejected += 1
        tried += 1
    print(f"\nconfig fuzzing: {tried} inputs, {rejected} rejected with exit 2, none with a traceback")
    assert tried >= 350 and rejected >= 0.75 * tried


def load_config_text(text, tmp_path):
    p = tmp_path / "printed.toml"
    p.write_text(text)
    return load_config(p)


FLOATS = ["0", "-0", "1", "-1", "0.5", "1e-300", "1e300", "-1e300", "nan", "inf", "-inf", "abc", "", "1,5", "0x10", "--"]
INTS = ["0", "1", "-1", "2", "7", "1.5", "1e3", "abc", "", "99999999999999999999", "-99999999999999999999"]


def random_argv(rng, tmp_path, dirs):
    def pick(seq):
        return seq[int(rng.integers(len(seq)))]

    odd_files = [str(tmp_path / "binary.toml"), str(tmp_path / "empty.toml"), str(tmp_path), "/proc/self/mem"]
    cmd = pick(["sweep", "sweep", "grasp", "grasp", "mjcf", "improve", "evaluate", "", "swep", "--help", "-x",
                "report", "--reproduction"])
    if cmd == "sweep":
        argv = ["sweep"]
        if rng.random() < 0.4:
            argv.append(pick([str(CONFIGS / "default.toml"), str(tmp_path / "nope.toml"), "", *odd_files]))
        for flag, values in (("--restarts", INTS), ("--seed", INTS), ("--chunk", INTS), ("--lanes", INTS),
                             ("--devices", ["all", "0", "-1", "1", "2", "99", "x", "", "1.5"]),
                             ("--sharding", ["replicas", "spmd", "mesh", ""])):
            if rng.random() < (0.5 if flag in ("--restarts", "--seed", "--chunk") else 0.2):
                argv += [flag, pick(values)]
        if rng.random() < 0.2:
            argv += ["--resume", pick(dirs)]
        for flag in ("--thesis-constraints", "--no-history", "--no-plots", "--no-contact-check", "--bogus",
                     "--restart", "--print-conf", "--no-compile-cache"):
            if rng.random() < 0.1:
                argv.append(flag)
        if rng.random() < 0.3:
            argv += ["--out", pick([str(tmp_path / "o"), str(tmp_path / "file.txt"), str(tmp_path / "file.txt" / "sub"),
                                    "/proc/graspjax_fuzz", ""])]
        return argv + ["--print-config"] if "--resume" not in argv or rng.random() < 0.5 else argv
    if cmd == "grasp":
        argv = ["grasp"]
        if rng.random() < 0.3:
            argv.append(pick([str(CONFIGS / "grasps" / "grasp_sphere_4cm.toml"), str(tmp_path / "nope.toml"),
                              str(CONFIGS / "default.toml"), *odd_files]))
        for flag in ("--mu", "--fingertip-radius"):
            if rng.random() < 0.6:
                argv += [flag, pick(FLOATS)]
        for flag in ("--json", "--reproduction", "--repro"):
            if rng.random() < 0.3:
                argv.append(flag)
        return argv
    if cmd == "mjcf":
        argv = ["mjcf"]
        if rng.random() < 0.9:
            argv += ["--out", pick([str(tmp_path / "h.xml"), str(tmp_path / "no" / "dir" / "h.xml"), str(tmp_path), "",
                                    "/proc/graspjax_fuzz.xml", str(tmp_path / "file.txt" / "h.xml")])]
        if rng.random() < 0.7:
            argv += ["--fingertip-radius", pick(FLOATS)]
        return argv
    if cmd in ("improve", "evaluate"):
        argv = [cmd]
        if rng.random() < 0.9:
            argv.append(pick(dirs))
        if cmd == "improve" and rng.random() < 0.5:
            argv += ["--steps", pick(INTS)]
        if cmd == "improve" and rng.random() < 0.3:
            argv += ["--method", pick(["sign", "line_search", "newton", ""])]
        if cmd == "evaluate" and rng.random() < 0.3:
            argv.append(pick(["--all", "--al"]))
        return argv
    return [cmd] if cmd else []


def sweep_dirs(tmp_path):
    """Directories that look like (broken) sweep outputs."""
    dirs = [str(tmp_path / "missing"), str(CONFIGS / "default.toml")]
    contents = {
        "empty": {},
        "bad_json": {"summary.json": "{not json"},
        "list_json": {"summary.json": "[1, 2]"},
        "no_config": {"summary.json": json.dumps({"best": {"restart": 0}})},
        "bad_config": {"summary.json": json.dumps({"config": {"problem": {"formulation": "x"}}, "best": {"restart": 0}})},
        "no_best": {"summary.json": json.dumps({"config": config_to_dict(SweepConfig()), "best": None})},
        "bad_best": {"summary.json": json.dumps({"config": config_to_dict(SweepConfig()), "best": {"restart": 0}})},
        "bad_best2": {"summary.json": json.dumps({"config": config_to_dict(SweepConfig()),
                                                  "best": {"restart": 0, "p_world_contact_m": [[1, 2]], "wrist": [0]}})},
        "npz_garbage": {"summary.json": json.dumps({"config": config_to_dict(SweepConfig())}), "grasps.npz": "PK garbage"},
        "manifest_garbage": {"checkpoint/manifest.json": "{\"format\": 1"},
        "manifest_wrong": {"checkpoint/manifest.json": json.dumps({"format": 1, "chunks": {}, "fingerprint": {"chunk": 0}})},
        "manifest_cfg": {"checkpoint/manifest.json": json.dumps({"format": 1, "chunks": {}, "n_chunks": 1, "fingerprint":
                                                                 {"chunk": 2, "history": True, "config": {"oops": {}}}})},
    }
    from graspjax.io.files import savez_atomic

    for name, files in contents.items():
        d = tmp_path / name
        d.mkdir()
        if name.startswith("bad_best") or name in ("bad_config",):
            savez_atomic(d / "grasps.npz", q=np.zeros((2, 3)), wrist=np.zeros((2, 6)), feasible=np.ones(2, bool),
                         objective=np.zeros(2))
        for rel, text in files.items():
            (d / rel).parent.mkdir(parents=True, exist_ok=True)
            (d / rel).write_text(text)
        dirs.append(str(d))
    return dirs


def test_fuzz_command_line(tmp_path, capsys):
    from graspjax.cli.outdir import OutputLock

    rng = np.random.default_rng(SEED + 1)
    (tmp_path / "file.txt").write_text("not a directory")
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00\x81[problem]\x00" * 8)
    (tmp_path / "empty.toml").write_text("# nothing\n")
    dirs = sweep_dirs(tmp_path)
    locked = tmp_path / "locked"  # a complete sweep's files, held by "another process": refused, never run
    locked.mkdir()
    from graspjax.io.files import file_digest, savez_atomic, write_json_atomic

    npz = savez_atomic(locked / "grasps.npz", q=np.zeros((1, 15)), wrist=np.zeros((1, 6)), feasible=np.ones(1, bool),
                       objective=np.zeros(1))
    write_json_atomic(locked / "summary.json", {"config": config_to_dict(SweepConfig()), "complete": True,
                                                "best": {"restart": 0, "p_world_contact_m": [[0.02, 0, 0]] * 5,
                                                         "wrist": [0.0] * 6},
                                                "files": {"grasps.npz": file_digest(npz)}})
    dirs.append(str(locked))
    tried = locked_refused = 0
    codes = {0: 0, 2: 0}
    with OutputLock(locked, "sweep"):
        for _ in range(260):
            argv = random_argv(rng, tmp_path, dirs)
            (tmp_path / "h.xml").unlink(missing_ok=True)
            code, out, err = run(argv)
            check_outcome(argv, code, out, err)
            codes[code] += 1
            if code == 2 and argv[:1] == ["mjcf"]:  # nothing written for a rejected input
                assert not (tmp_path / "h.xml").exists(), argv
            if argv[:2] in (["improve", str(locked)], ["evaluate", str(locked)]) and set(argv[2:]) <= {"--all"}:
                assert "in use by graspjax sweep" in err, (argv, err)
                locked_refused += 1
            tried += 1
    assert not pathlib.Path("/proc/graspjax_fuzz").exists() and (tmp_path / "file.txt").read_text() == "not a directory"
    assert not any(p.name.endswith(".tmp") for p in tmp_path.rglob("*"))  # no temporary left anywhere
    print(f"\ncommand-line fuzzing: {tried} command lines, exit 0: {codes[0]}, exit 2: {codes[2]}, no traceback")
    assert tried == 260 and codes[2] >= 120 and codes[0] >= 10 and locked_refused >= 1
