# Where things live. WINDPLAN_ROOT is set by the root scripts to the repository root.
root_dir: ${oc.env:WINDPLAN_ROOT,.}
data_dir: ${paths.root_dir}/data
log_dir: ${paths.root_dir}/outputs
# Dataset campaigns write (and resume) in <dataset_dir>/<campaign name>: a plain rerun continues a campaign.
dataset_dir: ${paths.root_dir}/datasets
# The run's own directory (Hydra's); tests override it with a temporary path.
output_dir: ${hydra:runtime.output_dir}
