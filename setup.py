"""Packaging that pyproject.toml cannot say: ship ``config/`` and ``tables/*.toml`` inside the wheel.

Everything else is in pyproject.toml.  A person keeps and names these files at
the repository root (``rasauv sim config/scenarios/turns.toml``); a wheel must
carry them as package data, because an installed rasauv has no checkout to
read them from.  ``package_dir`` maps the two root folders to
``bridge/_shipped/config`` and ``bridge/_shipped/tables`` in the wheel, where
:mod:`bridge.shipped` finds them (in a checkout it reads the root folders
themselves).  A list of extra packages beside the ones found is the one thing
``[tool.setuptools]`` cannot declare, hence this file.  Built tables
(``tables/<name>/``) are never shipped: only the specs.
"""

from setuptools import find_packages, setup

_SHIPPED = {"bridge._shipped.config": "config", "bridge._shipped.tables": "tables"}

setup(
    packages=[*find_packages(include=["vehicle_model*", "autonomy*", "bridge*"]), *_SHIPPED],
    package_dir=_SHIPPED,
    package_data={
        "": ["py.typed"],
        "bridge._shipped.config": ["**/*"],  # every file a person puts in config/ is meant to ship
        "bridge._shipped.tables": ["*.toml", "README.md"],
    },
    include_package_data=False,  # exactly the files above, whatever a VCS plug-in would add
)
