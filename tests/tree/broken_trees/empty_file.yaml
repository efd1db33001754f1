# expect: 1:1: file is empty
