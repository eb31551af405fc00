# expect key: 
# expect message: invalid YAML at line
name: x
robot: [1, 2
