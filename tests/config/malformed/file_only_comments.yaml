# expect: the file is empty
# nothing but comments here

