# Includes b.yaml, which includes this file back.
include: [b.yaml]
params: {x: 1}
