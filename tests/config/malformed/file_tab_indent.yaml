# expect: not valid YAML (line
name: x
network:
	topology: {kind: full}
