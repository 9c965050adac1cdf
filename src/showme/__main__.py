from showme.cli import main

main()
