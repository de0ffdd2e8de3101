"""Rebuild the intersphinx inventories of ``docs/_intersphinx/`` (CI builds the docs offline).

Run from the repository root: ``python docs/_intersphinx/make_inventories.py [--debian DIR]``.

Two kinds of inventory:

* **Copied** — ``python.inv``, ``attrs.inv``, ``pandas.inv`` are the ``objects.inv`` files that
  Sphinx wrote for those projects' own documentation, as Debian 12 (bookworm) ships it:
  ``python3.11-doc`` (Python 3.11.2), ``python-attr-doc`` (attrs 22.2.0) and
  ``python-pandas-doc`` (pandas 1.5.3). With ``--debian DIR`` the script fetches the three
  packages with ``apt-get download`` into ``DIR``, unpacks them with ``dpkg -x`` (nothing is
  installed) and copies the inventories. The links point to the projects' current sites
  (``docs/conf.py``'s ``intersphinx_mapping``); these versions are older than the ones asf runs
  with, but the pages of the objects asf's documentation refers to have the same addresses.
* **Curated** — numpy, matplotlib, PettingZoo and Gymnasium have no documentation package in
  Debian 12, so ``numpy.inv``, ``matplotlib.inv``, ``pettingzoo.inv`` and ``gymnasium.inv`` are
  written here from :data:`CURATED`: exactly the objects asf's documentation refers to, each with
  the address of its entry on the project's site (Sphinx's anchor: the object's full name). A
  new reference to one of these projects that is not listed fails the nitpicky build (``-n``);
  add it to :data:`CURATED` and run this script.

The format is Sphinx's version 2 inventory: a four-line header, then zlib-compressed lines
``name domain:role priority uri display-name`` (``$`` in the URI stands for the name, ``-`` for a
display name equal to the name); ``sphinx.util.inventory`` reads it.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import zlib
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: Copied inventories: output file -> (Debian package, path of objects.inv inside the package).
DEBIAN = {
    "python.inv": ("python3.11-doc", "usr/share/doc/python3.11/html/objects.inv"),
    "attrs.inv": ("python-attr-doc", "usr/share/doc/python-attr-doc/html/objects.inv"),
    "pandas.inv": ("python-pandas-doc", "usr/share/doc/python-pandas-doc/html/objects.inv"),
}

#: Curated inventories: output file -> (project, version, [(name, domain:role, relative URI)]).
#: The URIs are relative to the base URL of the project in docs/conf.py's intersphinx_mapping.
CURATED: dict[str, tuple[str, str, list[tuple[str, str, str]]]] = {
    "numpy.inv": (
        "NumPy",
        "stable",
        [
            ("numpy", "py:module", "reference/index.html#module-numpy"),
            ("numpy.ndarray", "py:class", "reference/generated/numpy.ndarray.html#numpy.ndarray"),
            ("numpy.dtype", "py:class", "reference/generated/numpy.dtype.html#numpy.dtype"),
            ("numpy.int64", "py:class", "reference/arrays.scalars.html#numpy.int64"),
            ("numpy.float64", "py:class", "reference/arrays.scalars.html#numpy.float64"),
            ("numpy.bool", "py:class", "reference/arrays.scalars.html#numpy.bool"),
            ("numpy.bool_", "py:class", "reference/arrays.scalars.html#numpy.bool_"),
            ("numpy.uint8", "py:class", "reference/arrays.scalars.html#numpy.uint8"),
            (
                "numpy.random.Generator",
                "py:class",
                "reference/random/generator.html#numpy.random.Generator",
            ),
            (
                "numpy.random.default_rng",
                "py:function",
                "reference/random/generator.html#numpy.random.default_rng",
            ),
            ("numpy.savez", "py:function", "reference/generated/numpy.savez.html#numpy.savez"),
            (
                "numpy.savez_compressed",
                "py:function",
                "reference/generated/numpy.savez_compressed.html#numpy.savez_compressed",
            ),
            ("numpy.load", "py:function", "reference/generated/numpy.load.html#numpy.load"),
            ("numpy.typing.ArrayLike", "py:data", "reference/typing.html#numpy.typing.ArrayLike"),
            ("numpy.typing.NDArray", "py:data", "reference/typing.html#numpy.typing.NDArray"),
        ],
    ),
    "matplotlib.inv": (
        "Matplotlib",
        "stable",
        [
            ("matplotlib", "py:module", "index.html#module-matplotlib"),
            (
                "matplotlib.axes.Axes",
                "py:class",
                "api/_as_gen/matplotlib.axes.Axes.html#matplotlib.axes.Axes",
            ),
            (
                "matplotlib.figure.Figure",
                "py:class",
                "api/_as_gen/matplotlib.figure.Figure.html#matplotlib.figure.Figure",
            ),
        ],
    ),
    "pettingzoo.inv": (
        "PettingZoo",
        "stable",
        [
            ("pettingzoo", "py:module", "index.html#module-pettingzoo"),
            (
                "pettingzoo.utils.env.ParallelEnv",
                "py:class",
                "api/parallel/#pettingzoo.utils.env.ParallelEnv",
            ),
            (
                "pettingzoo.ParallelEnv",
                "py:class",
                "api/parallel/#pettingzoo.utils.env.ParallelEnv",
            ),
        ],
    ),
    "gymnasium.inv": (
        "Gymnasium",
        "stable",
        [
            ("gymnasium", "py:module", "index.html#module-gymnasium"),
            ("gymnasium.spaces.Space", "py:class", "api/spaces/#gymnasium.spaces.Space"),
            (
                "gymnasium.spaces.Discrete",
                "py:class",
                "api/spaces/fundamental/#gymnasium.spaces.Discrete",
            ),
            (
                "gymnasium.spaces.MultiDiscrete",
                "py:class",
                "api/spaces/fundamental/#gymnasium.spaces.MultiDiscrete",
            ),
            ("gymnasium.spaces.Box", "py:class", "api/spaces/fundamental/#gymnasium.spaces.Box"),
        ],
    ),
}


def write_inventory(
    path: Path, project: str, version: str, entries: list[tuple[str, str, str]]
) -> None:
    """Write a version 2 Sphinx inventory of ``entries`` to ``path``."""
    header = (
        "# Sphinx inventory version 2\n"
        f"# Project: {project}\n"
        f"# Version: {version}\n"
        "# The remainder of this file is compressed using zlib.\n"
    )
    lines = "".join(f"{name} {role} 1 {uri} -\n" for name, role, uri in sorted(entries))
    path.write_bytes(header.encode() + zlib.compress(lines.encode(), 9))


def copy_from_debian(work: Path) -> None:
    """Fetch the Debian documentation packages into ``work`` and copy their inventories here."""
    work.mkdir(parents=True, exist_ok=True)
    packages = sorted({package for package, _ in DEBIAN.values()})
    subprocess.run(["apt-get", "download", *packages], cwd=work, check=True)
    unpacked = work / "unpacked"
    for deb in sorted(work.glob("*.deb")):
        subprocess.run(["dpkg", "-x", str(deb), str(unpacked)], check=True)
    for out, (_, inner) in DEBIAN.items():
        shutil.copyfile(unpacked / inner, HERE / out)
        print(f"copied {out} from {inner}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--debian",
        nargs="?",
        const="",
        metavar="DIR",
        help="also fetch the Debian doc packages (into DIR, default a temporary folder) and copy "
        "python.inv, attrs.inv and pandas.inv from them",
    )
    args = parser.parse_args()
    if args.debian is not None:
        if args.debian:
            copy_from_debian(Path(args.debian))
        else:
            with tempfile.TemporaryDirectory() as tmp:
                copy_from_debian(Path(tmp))
    for out, (project, version, entries) in CURATED.items():
        write_inventory(HERE / out, project, version, entries)
        print(f"wrote {out} ({len(entries)} objects)")


if __name__ == "__main__":
    main()
