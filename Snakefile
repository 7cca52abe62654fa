# Build the audio-visual speech corpus: `snakemake -c2` (profile workflow/profiles/default).
from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/cluster.smk"
include: "workflow/rules/sample.smk"
include: "workflow/rules/probe.smk"
include: "workflow/rules/sync.smk"
include: "workflow/rules/propose.smk"
include: "workflow/rules/segment.smk"
include: "workflow/rules/normalize.smk"
include: "workflow/rules/facemap.smk"
include: "workflow/rules/proxy.smk"
include: "workflow/rules/release.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/viewer.smk"


rule all:
    default_target: True
    input:
        release_receipt(),
        qc_outputs(),
        viewer_pages(),
        review_outputs(),
