"""`cmake --install` puts the package under the prefix, where it imports without the build tree and finds the
installed libccap by its RPATH."""
import os
import subprocess
import sys

import pytest

BUILD_DIR = os.environ.get("CCAP_BUILD_DIR")


@pytest.mark.skipif(not BUILD_DIR, reason="run from ctest (CCAP_BUILD_DIR)")
def test_installed_package_imports(tmp_path):
    prefix = tmp_path / "prefix"
    subprocess.run([os.environ.get("CMAKE_COMMAND", "cmake"), "--install", BUILD_DIR, "--prefix", str(prefix)],
                   check=True, stdout=subprocess.DEVNULL)
    site = os.path.join(prefix, os.environ["CCAP_PYTHON_INSTALL_DIR"])
    env = {"PATH": os.environ.get("PATH", ""), "PYTHONPATH": site, "PYTHONDONTWRITEBYTECODE": "1"}
    probe = ("import ccap, os, sys; m = ccap._ccap.__file__; "
             "libs = [l.split()[-1] for l in open('/proc/self/maps') if 'libccap.so' in l]; "
             "print(os.path.dirname(ccap.__file__)); print(libs[0])")
    r = subprocess.run([sys.executable, "-c", probe], env=env, cwd=tmp_path, stdout=subprocess.PIPE, text=True, check=True)
    package, lib = r.stdout.split()
    assert package == os.path.join(site, "ccap")
    assert os.path.realpath(lib).startswith(os.path.realpath(prefix / "lib"))
