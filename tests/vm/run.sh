#!/usr/bin/env bash
# Boots Debian's stock kernel under qemu (software emulation) with a small
# initramfs and runs the USB tests against the real kernel USB stack: a
# Pololu Maestro built from FunctionFS + dummy_hcd (tests/vm/maestro_gadget.c)
# and libusb + tendon's Maestro driver on the host side of the same guest
# (tests/vm/usb_client.c), plus `tendon hw list`. The host machines that build
# tendon have no USB in their kernel, hence the VM (../shared/notes/kernel-vm.md).
#
# usage: run.sh BUILD_DIR
# Exit: 0 all passed, 1 a failure (or the guest hung or panicked), 77 skipped
# because qemu, busybox or the kernel package cannot be had on this machine.
# Environment: TN_VM_CACHE (where the kernel is kept between runs, default
# BUILD_DIR/vm-cache).
set -u
build=$(cd "${1:?usage: run.sh BUILD_DIR}" && pwd)
here=$(cd "$(dirname "$0")" && pwd)
cache=${TN_VM_CACHE:-$build/vm-cache}
skip() { echo "SKIP vm: $*"; exit 77; }

for tool in qemu-system-x86_64 cpio depmod gzip dpkg-deb; do
  command -v "$tool" >/dev/null 2>&1 || skip "$tool not installed (./setup.sh installs it)"
done
busybox=$(command -v busybox) || skip "busybox-static not installed"
file -L "$busybox" 2>/dev/null | grep -q 'statically linked' ||
  ldd "$busybox" 2>&1 | grep -q 'not a dynamic' || skip "busybox is not the static build"
for f in usb_client maestro_gadget tendon; do
  [ -x "$build/$f" ] || skip "$build/$f not built"
done

# The kernel: resolve the current ABI package, download it once, extract only
# the kernel image and the module trees the tests need.
mkdir -p "$cache"
kdir="$cache/kernel"
if [ ! -f "$kdir/ok" ]; then
  pkg=$(apt-cache depends linux-image-amd64 2>/dev/null |
        awk '/Depends: linux-image-[0-9]/{print $2; exit}')
  if [ -z "$pkg" ]; then
    apt-get update -qq >/dev/null 2>&1 || true
    pkg=$(apt-cache depends linux-image-amd64 2>/dev/null |
          awk '/Depends: linux-image-[0-9]/{print $2; exit}')
  fi
  [ -n "$pkg" ] || skip "cannot resolve linux-image-amd64"
  rm -rf "$kdir" && mkdir -p "$kdir"
  (cd "$cache" && rm -f linux-image-*.deb &&
     apt-get download "$pkg" >/dev/null 2>&1) || skip "cannot download $pkg"
  dpkg-deb --fsys-tarfile "$cache"/linux-image-*.deb |
    tar -x -C "$kdir" --wildcards './boot/*' './lib/modules/*/modules.*' \
      './lib/modules/*/kernel/drivers/usb/*' './lib/modules/*/kernel/fs/configfs/*' ||
    skip "cannot unpack $pkg"
  rm -f "$cache"/linux-image-*.deb
  kver=$(ls "$kdir/lib/modules")
  # The guard the notes ask for: the modules this test needs are there.
  for opt in CONFIG_USB_DUMMY_HCD=m CONFIG_USB_F_FS=m CONFIG_USB_CONFIGFS_F_FS=y \
             CONFIG_CONFIGFS_FS=m CONFIG_DEVTMPFS=y; do
    grep -qx "$opt" "$kdir/boot/config-$kver" || skip "kernel $kver lacks $opt"
  done
  depmod -b "$kdir" "$kver" || skip "depmod failed"
  touch "$kdir/ok"
fi
kver=$(ls "$kdir/lib/modules")

# The initramfs.
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
mkdir -p "$root"/{bin,dev,proc,sys,tmp,lib/modules,mods}
cp "$busybox" "$root/bin/busybox"
cp "$build/maestro_gadget" "$root/bin/"
for prog in usb_client tendon; do
  cp "$build/$prog" "$root/bin/"
  # Dynamic programs take their libraries and loader along, at the same paths.
  ldd "$build/$prog" | grep -oE '/[^ ]+' | while read -r lib; do
    mkdir -p "$root$(dirname "$lib")"
    cp -L "$lib" "$root$lib"
  done
done
n=0
for mod in usb-common usbcore udc-core dummy_hcd configfs libcomposite usb_f_fs; do
  modprobe -d "$kdir" -S "$kver" --show-depends "$mod" | awk '/^insmod/{print $2}'
done | awk '!seen[$0]++' | while read -r ko; do
  n=$((n + 1))
  cp "$ko" "$root/mods/$(printf '%02d' "$n")-$(basename "$ko")"
done
cat >"$root/init" <<'EOF'
#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
mount -t tmpfs tmpfs /tmp
for m in /mods/*.ko; do insmod "$m" || echo "FAIL vm.insmod $m"; done
mount -t configfs none /sys/kernel/config
G=/sys/kernel/config/usb_gadget/g1
mkdir -p $G/strings/0x409 $G/configs/c.1 $G/functions/ffs.maestro
echo 0x1ffb > $G/idVendor
echo 0x008a > $G/idProduct
echo 00123456 > $G/strings/0x409/serialnumber
echo Pololu > $G/strings/0x409/manufacturer
echo "Pololu Mini Maestro 12-Channel USB Servo Controller" > $G/strings/0x409/product
ln -s $G/functions/ffs.maestro $G/configs/c.1/
mkdir -p /dev/ffs-maestro
mount -t functionfs maestro /dev/ffs-maestro
/bin/maestro_gadget /dev/ffs-maestro /tmp/gadget.ready &
i=0; while [ ! -f /tmp/gadget.ready ] && [ $i -lt 100 ]; do sleep 0.05; i=$((i+1)); done
echo dummy_udc.0 > $G/UDC
# libusb sees devices that exist when it starts (no udev here): wait for it.
i=0
while ! grep -qs 1ffb /sys/bus/usb/devices/*/idVendor && [ $i -lt 100 ]; do
  sleep 0.05; i=$((i+1))
done
grep -qs 1ffb /sys/bus/usb/devices/*/idVendor && echo "PASS vm.enumerated" || echo "FAIL vm.enumerated"
out=$(/bin/tendon hw list 2>&1)
echo "$out" | grep -q '1ffb:008a' && echo "PASS hw.list_usb" || { echo "FAIL hw.list_usb"; echo "$out"; }
/bin/usb_client $G/UDC
echo "TN-VM-DONE"
poweroff -f
EOF
chmod +x "$root/init"
(cd "$root" && find . | cpio -o -H newc 2>/dev/null | gzip -1) >"$root.cpio.gz"

log="$build/vm-usb.log"
timeout 180 qemu-system-x86_64 -accel tcg -smp 1 -m 512 -nodefaults -display none \
  -serial stdio -no-reboot -kernel "$kdir/boot/vmlinuz-$kver" -initrd "$root.cpio.gz" \
  -append "console=ttyS0 panic=-1 quiet" </dev/null 2>&1 | tr -d '\r' >"$log"
rm -f "$root.cpio.gz"
grep -E '^(PASS|FAIL) ' "$log"
pass=$(grep -c '^PASS ' "$log")
fail=$(grep -c '^FAIL ' "$log")
if ! grep -q '^TN-VM-DONE' "$log"; then
  echo "FAIL vm.poweroff: the guest did not finish (hang, panic or timeout); see $log"
  tail -20 "$log"
  fail=$((fail + 1))
fi
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ] && [ "$pass" -gt 0 ]
