# expect: 2:11: cannot include 'no_such_params.yaml': no such file
include: [no_such_params.yaml]
trees:
  harvest:
    root: Detect
