"""Packaging beyond pyproject.toml: the shipped cases and meshes (top-level cases/ and meshes/
in the source tree) are installed as package data, as hybrid/cases and hybrid/meshes, so that
``hybrid cases`` and ``hybrid run sod_fv`` work from any folder (cases name their meshes as
../meshes/NAME.msh, which holds in both layouts)."""
from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["hybrid*"]) + ["hybrid.cases", "hybrid.meshes"],
    package_dir={"hybrid.cases": "cases", "hybrid.meshes": "meshes"},
    package_data={"hybrid.cases": ["*.toml"], "hybrid.meshes": ["*.msh"],
                  "hybrid.studies": ["data/*.csv", "data/*.json"]},
)
