#!/bin/sh
# In the image's build stage: a virtual environment at VENV (made, or one made before) with
# what pip is given, then without what the package never loads.
#
#   install-venv.sh VENV PIP-INSTALL-ARGUMENTS...
#
# The environment is made without pip (a bare Debian python3 has none): pip is run from its
# wheel in /wheels when the wheelhouse has wheels (then nothing but /wheels is read: no
# network), else the base's own pip installs into it from PyPI.
# Dropped afterwards: test suites, C++ headers and Cython sources, pyarrow's Flight RPC and S3
# file system (50 MB of pyarrow's 160: pyarrow.fs imports without S3, pyarrow.flight is never
# imported) and the link-time copies of libarrow_python. docker/test.sh checks the image's
# case-base stores (.arrow and .parquet), search and campaigns after this.
set -eu
venv=${1:?usage: install-venv.sh VENV PIP-INSTALL-ARGUMENTS...}
shift
[ -x "$venv/bin/python" ] || python3 -m venv --without-pip "$venv"
if ls /wheels/*.whl >/dev/null 2>&1; then
    "$venv/bin/python" "$(ls /wheels/pip-*.whl | head -n 1)/pip" install --no-cache-dir \
        --no-index --find-links /wheels "$@"
else
    python3 -m pip --python "$venv/bin/python" install --no-cache-dir "$@"
fi
site=$(echo "$venv"/lib/python3*/site-packages)
find "$site" -depth -type d -name tests -exec rm -rf {} +
pa="$site/pyarrow"
if [ -d "$pa" ]; then
    rm -rf "$pa/include" "$pa/src"
    rm -f "$pa"/libarrow_flight.so* "$pa"/libarrow_python_flight.so* "$pa"/_flight.*.so \
          "$pa"/libarrow_s3.so* "$pa"/_s3fs.*.so \
          "$pa"/libarrow_python.so "$pa"/libarrow_python.so.*.*.*
    find "$pa" \( -name '*.pxd' -o -name '*.pyx' -o -name '*.h' \) -delete
fi
