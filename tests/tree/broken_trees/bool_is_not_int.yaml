# expect: 6:23: harvest/Retry: parameter 'num_failures' expects int, got bool True
trees:
  harvest:
    root:
      Retry:
        num_failures: true
        child: Detect
