# expect key: 
# expect message: invalid YAML at line
name: x
robot:
	dh: 1
