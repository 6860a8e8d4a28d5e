"""Package list only; metadata lives in pyproject.toml.

conf/ sits at the top of the repository and is installed as the package data ``ncm_cli/conf``,
so an installed ``ncm`` finds its configs from any working directory.
"""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["ncm_cli", "ncm_cli.*"]) + ["ncm_cli.conf"],
    package_dir={"ncm_cli.conf": "conf"},
)
