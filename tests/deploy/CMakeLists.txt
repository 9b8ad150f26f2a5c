# Deploy checks (label deploy): the Dockerfile, the Kubernetes manifests, the systemd unit and
# the balancer configs, checked structurally against the real binaries (docker and a cluster do
# not run here); see check_deploy.py.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME deploy_check
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_deploy.py ${PROJECT_SOURCE_DIR}
          $<TARGET_FILE:ptsil-server> $<TARGET_FILE:ptsil-client>)
set_tests_properties(deploy_check PROPERTIES LABELS deploy TIMEOUT 120)
