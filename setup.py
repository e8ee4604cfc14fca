"""Build hook only (the metadata is in pyproject.toml): the dashboard's pages live in the top-level frontend/
folder and go into the wheel as the package data ``throwlab/_frontend``, where the server finds them when it
is installed rather than run from a checkout (api/main.py ``_frontend_dir``)."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithFrontend(build_py):
    def run(self) -> None:
        super().run()
        src = Path(__file__).resolve().parent / "frontend"
        if src.is_dir() and not getattr(self, "editable_mode", False):   # an editable install uses the checkout
            shutil.copytree(src, Path(self.build_lib) / "throwlab" / "_frontend", dirs_exist_ok=True)


setup(cmdclass={"build_py": BuildPyWithFrontend})
