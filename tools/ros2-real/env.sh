# Source this to run rclpy on an installed rmw_zenoh_cpp with ROS 2's PyPI wheels.
#
#   FLUIDSWARM_ROS_VENV=DIR FLUIDSWARM_RMW_PREFIX=DIR . tools/ros2-real/env.sh
#
# FLUIDSWARM_ROS_VENV: a python venv holding the ROS 2 wheels (`ros-kilted-rclpy`,
# the geometry, nav and sensor messages) and eclipse-zenoh; FLUIDSWARM_RMW_PREFIX: the
# install prefix of rmw_zenoh_cpp (its lib/librmw_zenoh_cpp.so and share/) and of the
# zenoh-c it links. With a ROS 2 installed from its Debian packages none of this is
# needed: `source /opt/ros/<distro>/setup.bash` and `RMW_IMPLEMENTATION=rmw_zenoh_cpp`.
#
# The wheels need two things set by hand (docs/field.md, "Trying it against the real
# rmw_zenoh_cpp"):
# - their librcl.so is linked straight to librmw_fastrtps_cpp.so (the set has no
#   librmw_implementation.so), so a directory first on the library path names
#   rmw_zenoh_cpp by that name;
# - their bootstrap re-executes python with the library path rebuilt in random order,
#   which finds that link in some runs only: it is marked done, and the wheels'
#   library directories are put on the path here, in a fixed order.

: "${FLUIDSWARM_ROS_VENV:?set FLUIDSWARM_ROS_VENV to the venv holding the ROS 2 wheels}"
: "${FLUIDSWARM_RMW_PREFIX:?set FLUIDSWARM_RMW_PREFIX to the install prefix of rmw_zenoh_cpp}"
if [ ! -f "$FLUIDSWARM_RMW_PREFIX/lib/librmw_zenoh_cpp.so" ]; then
  echo "env.sh: no lib/librmw_zenoh_cpp.so under $FLUIDSWARM_RMW_PREFIX" >&2
  return 1 2>/dev/null || exit 1
fi
_fs_site=$("$FLUIDSWARM_ROS_VENV/bin/python3" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
_fs_shim="$FLUIDSWARM_RMW_PREFIX/fluidswarm-rmw-shim"
mkdir -p "$_fs_shim"
ln -sfn "$FLUIDSWARM_RMW_PREFIX/lib/librmw_zenoh_cpp.so" "$_fs_shim/librmw_fastrtps_cpp.so"
_fs_libs="$_fs_shim:$FLUIDSWARM_RMW_PREFIX/lib:$FLUIDSWARM_ROS_VENV/lib"
for d in $(ls -d "$_fs_site"/ros_*.libs "$_fs_site"/*.libs 2>/dev/null | sort -u); do
  _fs_libs="$_fs_libs:$d"
done
export LD_LIBRARY_PATH="$_fs_libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export AMENT_PREFIX_PATH="$FLUIDSWARM_RMW_PREFIX:$FLUIDSWARM_ROS_VENV"
export RMW_IMPLEMENTATION=rmw_zenoh_cpp
export PATH="$FLUIDSWARM_ROS_VENV/bin:$PATH"
# Connect straight to the endpoint the session config names; no rmw_zenohd is waited for.
export ZENOH_ROUTER_CHECK_ATTEMPTS=-1
unset _fs_site _fs_shim _fs_libs d
