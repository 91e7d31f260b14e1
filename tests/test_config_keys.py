"""Every key of a --config file or a batch manifest is used, or refused by name (issue 27).

With a ``[bake]`` table, ``size = 64`` above it, an ``[other]`` table, or
``config = "b.toml"`` inside it were silently ignored (the bake ran at the default 2048);
``bit-depth`` and ``bit_depth`` both given, one of them was. Each is now an "unknown
setting" (or "given twice") error, exit 2, one line naming the key and the file.
"""

from __future__ import annotations

import json

import pytest
from test_bad_input import (
    HIGH_OBJ,
    LOW_OBJ,
    SMALL,
    assert_clean_failure,
    run_bake,
    run_main,
    write,
)

from bakecli.batch import parse_manifest
from bakecli.errors import InputError


@pytest.fixture
def pair(tmp_path):
    return write(tmp_path / "low.obj", LOW_OBJ), write(tmp_path / "high.obj", HIGH_OBJ)


CONFIGS = {
    "key above [bake]": ('size = 64\n[bake]\nsamples = 1\n', "unknown setting 'size'"),
    "[other] table": ('[bake]\nsize = 16\n[other]\nsize = 64\n',
                      "unknown setting 'other' (a table)"),
    "config inside [bake]": ('[bake]\nsize = 16\nconfig = "b.toml"\n',
                             "unknown setting 'config'"),
    "config at the top": ('size = 16\nconfig = "b.toml"\n', "unknown setting 'config'"),
    "a table without [bake]": ('size = 16\n[other]\nsize = 64\n', "unknown setting 'other'"),
    "one option twice": ('bit-depth = 16\nbit_depth = 8\nformat = "png"\n',
                         "setting 'bit_depth' is also given as 'bit-depth'"),
    "two names of one option": ('[bake]\nout = "a"\nout_dir = "b"\n', "is also given as"),
}


@pytest.mark.parametrize("case", sorted(CONFIGS))
def test_every_config_key_is_used_or_refused(pair, tmp_path, capsys, case):
    text, needle = CONFIGS[case]
    low, high = pair
    config = write(tmp_path / "bake.toml", text)
    write(tmp_path / "b.toml", "size = 64\n")
    out = tmp_path / "out"
    proc = run_main(capsys, low, high, "-o", out, *SMALL, "--config", config)
    assert_clean_failure(proc, 2, needle, str(config), out=out)


def test_a_key_above_bake_fails_in_a_real_process(pair, tmp_path):
    low, high = pair
    config = write(tmp_path / "bake.toml", "size = 64\n[bake]\nsamples = 1\n")
    proc = run_bake(low, high, "-o", tmp_path / "out", "--config", config)
    assert_clean_failure(proc, 2, "unknown setting 'size'", str(config))


def test_a_bake_table_alone_is_used(pair, tmp_path, capsys):
    """The accepted forms still bake with what they say (size 16 from [bake])."""
    low, high = pair
    config = write(tmp_path / "bake.toml", "[bake]\nsize = 16\nsamples = 1\n")
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", "--config", config, "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["size"] == [16, 16]


MANIFESTS = {
    "a setting above the tables": ({"size": 64, "job": [{}]}, "unknown setting(s) size"),
    "one setting twice in a job": ({"job": [{"bit-depth": 8, "bit_depth": 16}]},
                                   "job 1: setting 'bit_depth' is also given as"),
    "one setting twice in defaults": ({"defaults": {"max-miss": 0.5, "max_miss": 0.1},
                                       "job": [{}]}, "[defaults]: setting 'max_miss'"),
    "config in a job": ({"job": [{"config": "b.toml"}]}, "unknown setting(s) config"),
    "a table in defaults": ({"defaults": {"other": {"size": 64}}, "job": [{}]},
                            "unknown setting(s) other"),
}


@pytest.mark.parametrize("case", sorted(MANIFESTS))
def test_every_manifest_key_is_used_or_refused(tmp_path, case):
    data, needle = MANIFESTS[case]
    for entry in data["job"]:
        entry.update(low="low.obj", high="high.obj", out="out")
    with pytest.raises(InputError) as exc:
        parse_manifest(data, tmp_path, "m.toml")
    assert needle in str(exc.value) and "m.toml" in str(exc.value), str(exc.value)
