# expect: not valid YAML
steps: !!python/object:os.system ls
