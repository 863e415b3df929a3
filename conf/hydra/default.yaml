# Run directories of every task: outputs/<run_name>/<time> (run_name: the task's name, or what the
# task config sets, e.g. plan/<scenario>), sweeps in outputs/<task_name>-multirun/<time>/<job number>.
# The tasks never change directory; they write into paths.output_dir.
run:
  dir: ${paths.log_dir}/${oc.select:run_name,${task_name}}/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.log_dir}/${task_name}-multirun/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
