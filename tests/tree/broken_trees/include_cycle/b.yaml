# expect: 2:11: include cycle: a.yaml -> b.yaml -> a.yaml
include: [a.yaml]
params: {y: 2}
