# expect: a scenario must be a mapping
42
