"""params.yaml's download section is read strictly, and the sources' code defaults equal the file's values."""

import inspect

import pytest

from pipeline.core.params import ParamsError, project_section
from pipeline.sources.dispatch import SOURCE_KEYS, source_options


def _download(**changes):
    cfg = {k: (dict(v) if isinstance(v, dict) else v) for k, v in project_section("download").items()}
    for path, value in changes.items():
        node, *rest = path.split("__")
        if rest:
            cfg[node][rest[0]] = value
        else:
            cfg[node] = value
    return cfg


def test_the_shipped_section_is_valid():
    source, out, opts = source_options(project_section("download"))
    assert source == "synthetic" and out == "data/raw" and opts["flights"] > 0


@pytest.mark.parametrize("path,value,message", [
    ("synthetic__flight", 3, r"download.synthetic: unknown key\(s\) \['flight'\]"),
    ("s3__bucket_name", "x", r"download.s3: unknown key\(s\) \['bucket_name'\]"),   # an unused source's typo
    ("synthetic__flights", 1.5, r"download.synthetic.flights: expected int, got 1.5"),
    ("synthetic__images", "yes", r"download.synthetic.images: expected bool"),
    ("local__flights", 2.5, r"download.local.flights: expected int"),
    ("synthetic__parts", "part1", r"download.synthetic.parts: expected a list"),
    ("source", "ftp", r"download.source: 'ftp' is not one of"),
    ("outdir", "x", r"download: unknown key\(s\) \['outdir'\]"),
])
def test_typos_and_wrong_types_are_refused_with_key_and_section(path, value, message):
    with pytest.raises(ParamsError, match=message):
        source_options(_download(**{path: value}))


def test_a_missing_required_key_is_named():
    cfg = _download()
    del cfg["synthetic"]["seed"]
    with pytest.raises(ParamsError, match="download.synthetic: missing seed"):
        source_options(cfg)


def _defaults(fn):
    return {name: p.default for name, p in inspect.signature(fn).parameters.items()
            if p.default is not inspect.Parameter.empty}


@pytest.mark.parametrize("source", ["synthetic", "s3", "local"])
def test_code_defaults_equal_params_yaml(source):
    from pipeline.sources.s3.source import download
    from pipeline.sources.local import use_local
    from pipeline.sources.synthetic import generate

    fn = {"synthetic": generate, "s3": download, "local": use_local}[source]
    defaults = _defaults(fn)
    if "hash_files" in defaults:
        defaults["hash"] = defaults.pop("hash_files")
    shipped = project_section("download")[source]
    assert set(shipped) <= set(SOURCE_KEYS[source])
    compared = [k for k in shipped if k in defaults]
    assert compared, f"download.{source}: no key has a code default to compare"
    for key in compared:
        code = list(defaults[key]) if isinstance(defaults[key], tuple) else defaults[key]
        assert shipped[key] == code, f"download.{source}.{key}: params.yaml {shipped[key]!r}, code {code!r}"
