"""Build script: everything is declared in setup.cfg except the one mapping setup.cfg cannot express.

``zoo_hyperparams/`` stays at the top of the source tree (the zoo commands in the docs name it by
that path) and ships inside the wheel as the data package ``sb3_pfpn.zoo_hyperparams``:
``packages = find:`` in setup.cfg cannot add a package that lives outside ``sb3_pfpn/``.
"""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["sb3_pfpn", "sb3_pfpn.*"]), "sb3_pfpn.zoo_hyperparams"],
    package_dir={"sb3_pfpn.zoo_hyperparams": "zoo_hyperparams"},
)
