# No virtual root assistance (the paper; every evaluation app uses this).
name: none
