# @package train
# The authors' code as it runs by default (../shared/reference/README.md): learning rate 1e-4,
# raw readings (its min-max flag off). Used by +experiment=paper_protocol_authors.
lr: 1.0e-4
scaling: none
