# The slurm profile's two site settings (workflow/profiles/slurm/config.yaml): the
# partition and the account come from $CORPUS_SLURM_PARTITION and $CORPUS_SLURM_ACCOUNT.
# An unset variable would reach sbatch as its literal name; refuse before any job is
# submitted, with one line saying what to set (_refuse, common.smk). Other executors
# and profiles are not affected.
import os

_SLURM_SETTINGS = {
    "slurm_partition": (
        "CORPUS_SLURM_PARTITION",
        "<partition>",
        "the partition to submit to",
    ),
    "slurm_account": (
        "CORPUS_SLURM_ACCOUNT",
        "<account>",
        "the account to charge, empty for none",
    ),
}


def _unset_slurm_settings():
    """The profile's (variable, placeholder, meaning) whose variable is still unset."""
    settings = getattr(workflow, "resource_settings", None)
    defaults = getattr(settings, "default_resources", None)
    if defaults is None:
        return []
    return [
        setting
        for name, setting in _SLURM_SETTINGS.items()
        if name in defaults
        and f"${setting[0]}" in str(getattr(defaults[name], "raw", defaults[name]))
        and setting[0] not in os.environ
    ]


_unset = _unset_slurm_settings()
if _unset:
    _refuse(
        "workflow/profiles/slurm: "
        + " and ".join(f"{var} ({meaning})" for var, _, meaning in _unset)
        + (" is" if len(_unset) == 1 else " are")
        + " not set: export "
        + " ".join(f"{var}={example}" for var, example, _ in _unset)
        + " first; see README, 'Building on a cluster'"
    )
