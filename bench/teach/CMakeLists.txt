# The paper's experiments through `sailctl teach` (a script: bench/teach/run.sh).
# It needs saild and sailctl; `teach_experiments` builds both.
if(TARGET saild)
  add_custom_target(teach_experiments DEPENDS saild sailctl
    COMMENT "bench/teach/run.sh EXPERIMENT runs the experiments of docs/experiments.md")
endif()
