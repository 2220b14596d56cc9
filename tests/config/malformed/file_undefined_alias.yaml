# expect: not valid YAML
steps: *count
