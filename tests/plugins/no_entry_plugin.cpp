// Test plugin: a shared library without the posa_env_plugin function.

extern "C" __attribute__((visibility("default"))) int some_other_function() {
  return 0;
}
