# Sourced by the device-call scripts (gpu_rows.sh and the gpu_*_probe.sh): installs the
# wheels that ../shared/tools/gpu-wheels.sh put in WHEELS (default .whl; WHEELS=none
# where an earlier call on this machine installed them already) into SITE (default
# /tmp/site), puts SITE (where it exists) and the repository on PYTHONPATH, sets py (PY,
# default python3) and unbuffered output, and defines xla_flags and antfall_physics.
py=${PY:-python3}
wheels=${WHEELS:-.whl}
site=${SITE:-/tmp/site}
if ls "$wheels"/*.whl >/dev/null 2>&1; then
  $py -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target "$site" "$wheels"/*.whl || exit 1
fi
# The device image does not install this repository, so s3jax imports from $PWD, also
# under WHEELS=none (2026-12-25: a resumed call with WHEELS=none set no PYTHONPATH and
# stopped at "No module named 's3jax'").
pythonpath=$PWD
[ -d "$site" ] && pythonpath=$site:$pythonpath
export PYTHONPATH=$pythonpath${PYTHONPATH:+:$PYTHONPATH}
export PYTHONUNBUFFERED=1
# xla_flags FLAG...: the caller's XLA_FLAGS followed by FLAGs, without leading or trailing
# blanks: XLA reads a non-empty XLA_FLAGS that does not start with "--" as a file name and
# aborts (XLA_FLAGS=" " killed five rows of gpu_physics_probe.sh, 2026-12-17).
xla_flags() { local f; f="${XLA_FLAGS:-} $*"; f="${f#"${f%%[![:space:]]*}"}"; echo "${f%"${f##*[![:space:]]}"}"; }
# antfall_physics SECONDS BATCH ARG...: the probes' physics row, AntFall's physics alone
# (bench_envs.py) at BATCH envs, 20 control steps a timed call, 2 repeats, more
# bench_envs.py arguments after, under a timeout; its stdout and stderr for the caller
# to filter. An XLA_FLAGS=... before the call reaches bench_envs.py.
antfall_physics() {
  local limit=$1 batch=$2; shift 2
  timeout "$limit" $py experiments/bench_envs.py --envs antfall --batch-sizes "$batch" \
    --steps 20 --repeats 2 --no-yardstick "$@" 2>&1
}
