# expect key: 
# expect message: expected a mapping of config keys; got list
- 1
- 2
