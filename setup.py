"""Build script: everything is declared in setup.cfg except the one mapping setup.cfg cannot express.

``zoo_hyperparams/`` and ``benchmarks/grids/`` stay where they are in the source tree (the docs'
commands name them by those paths) and ship inside the wheel as the data packages
``sb3_pfpn.zoo_hyperparams`` and ``sb3_pfpn.benchmark_grids``: ``packages = find:`` in setup.cfg
cannot add a package that lives outside ``sb3_pfpn/``.
"""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["sb3_pfpn", "sb3_pfpn.*"]), "sb3_pfpn.zoo_hyperparams", "sb3_pfpn.benchmark_grids"],
    package_dir={"sb3_pfpn.zoo_hyperparams": "zoo_hyperparams", "sb3_pfpn.benchmark_grids": "benchmarks/grids"},
)
