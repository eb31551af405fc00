# expect key: 
# expect message: invalid YAML at line
name: x
robot:
  dh:
    rows: []
   links: []
